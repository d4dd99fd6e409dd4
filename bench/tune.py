import sys, time, dataclasses, json
from multiprocessing import Pool
from vehicle_sim.scenario import load_scenario
from tools.lockstep import run_once
from tools.metrics import summarize

def job(args):
    over, seed, method, dur = args
    s = load_scenario()
    s = dataclasses.replace(s, tracker=dataclasses.replace(s.tracker, **over.get("tracker", {})),
                            uavs=dataclasses.replace(s.uavs, **over.get("uavs", {})), city=dataclasses.replace(s.city, **over.get("city", {})))
    return run_once(s, seed, method, dur)

if __name__ == "__main__":
    over = json.loads(sys.argv[1]); n = int(sys.argv[2]); dur = float(sys.argv[3])
    t0 = time.time()
    with Pool(2) as pool:
        recs = pool.map(job, [(over, seed, m, dur) for seed in range(n) for m in ("independent", "cooperative")])
    by = {"independent": [r for r in recs if r.method == "independent"], "cooperative": [r for r in recs if r.method == "cooperative"]}
    s = summarize(by, "default", dur, 0)
    for m, v in s["methods"].items():
        print(m, "N %.1f E %.1f | team N %.1f E %.1f | anees %.2f | gc %.2f pc %.2f" % (v["mean_abs_north_m"], v["mean_abs_east_m"], v["team_mean_abs_north_m"], v["team_mean_abs_east_m"], v["anees"], v["gimbal_conflict_fraction"], v["path_conflict_fraction"]))
    print("improvement", s["improvement_pct"], "team", s["team_improvement_pct"], f"{time.time()-t0:.0f}s")
