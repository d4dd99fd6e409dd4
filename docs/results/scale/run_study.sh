#!/bin/sh
# The scale study (docs/results/scale.md): every experiment and bench behind it, from the
# repository root. About 5 hours on the 2-core host; the 16- and 32-UAV runs are most of it.
set -e
B=.venv/bin
E="$B/cooptrack experiment --jobs 2 --no-figures"
S=docs/results/scale

# 1. Event-triggered sharing on the default experiment (2 UAVs x 5 targets), paired with full
#    sharing at the paper's rates (docs/results/association/default): three KL thresholds; and on
#    a link that loses half its packets (paired with docs/results/share_rates/loss/hz10_loss0.5).
$E --runs 100 --methods cooperative --out $S/periodic2x5   # the default: its team link, by message
for t in 0.25 1 4; do
  $E --scenario $S/event2x5_kl$t/scenario.toml --runs 100 --methods cooperative --out $S/event2x5_kl$t
done
$E --scenario $S/event2x5_kl1/scenario.toml --runs 30 --methods cooperative --loss 0.5 --out $S/event2x5_kl1_loss0.5
#    After a track's turning lost or found became an event (the same scenario, seeds 1-30), on a
#    perfect link and at half the packets lost; and with each event repeated once.
$E --scenario $S/event2x5_kl1/scenario.toml --runs 30 --methods cooperative --out $S/event2x5_kl1_lost
$E --scenario $S/event2x5_kl1/scenario.toml --runs 30 --methods cooperative --loss 0.5 --out $S/event2x5_kl1_lost_loss0.5
$E --scenario $S/event2x5_kl1_rep1/scenario.toml --runs 30 --methods cooperative --out $S/event2x5_kl1_rep1
$E --scenario $S/event2x5_kl1_rep1/scenario.toml --runs 30 --methods cooperative --loss 0.5 --out $S/event2x5_kl1_rep1_loss0.5
$B/python bench/sharing_curve.py $S/fig_sharing_curve_2x5.png $S/periodic2x5 $S/event2x5_kl0.25 $S/event2x5_kl1 \
    $S/event2x5_kl4 $S/event2x5_kl1_lost

# 1b. The trade-off at 16 UAVs x 64 targets (the constant-density city of part 2, seeds 1-3,
#     paired with its event-sharing runs team/u16_t64): the paper's sharing at 10 and at 1 Hz,
#     and event sharing at 0.25 and 4 nats. A 10 Hz run takes about 20 minutes.
for v in periodic10 periodic1 kl0.25 kl4; do
  $E --scenario $S/curve16x64/$v/scenario.toml --runs 3 --methods cooperative --out $S/curve16x64/$v
done
$B/python bench/sharing_curve.py $S/fig_sharing_curve_16x64.png $S/curve16x64/periodic10 $S/curve16x64/periodic1 \
    $S/curve16x64/kl0.25 $S/team/u16_t64 $S/curve16x64/kl4

# 2. Teams of 2 to 32 UAVs at constant density (4 targets and about 281,000 m2 of city per UAV),
#    event sharing and path claims at 2 Hz (team/base.toml); fewer seeds for the larger teams.
$B/python bench/scale.py --scenario $S/team/base.toml --constant-density --uavs 2,4,8,16,32 \
    --targets-per-uav 4 --write-scenarios $S/team
$E --scenario $S/team/u2_t8/scenario.toml --runs 20 --methods independent,cooperative,custody --out $S/team/u2_t8
$E --scenario $S/team/u4_t16/scenario.toml --runs 10 --methods independent,cooperative,custody --out $S/team/u4_t16
$E --scenario $S/team/u8_t32/scenario.toml --runs 6 --methods independent,cooperative,custody --out $S/team/u8_t32
$E --scenario $S/team/u16_t64/scenario.toml --runs 4 --methods independent,cooperative,custody --out $S/team/u16_t64
$E --scenario $S/team/u32_t128/scenario.toml --runs 2 --methods independent,cooperative --out $S/team/u32_t128
#    Algorithm 2's shared path options capped at 4 instead of 8 (the same seeds, cooperative).
$B/python bench/path_options.py $S/team/u8_t32/scenario.toml 6 4 $S/team/u8_t32_cap4
$B/python bench/path_options.py $S/team/u16_t64/scenario.toml 4 4 $S/team/u16_t64_cap4

#    The same teams with one PATH_OPTIONS per decision instead of a PATH_CLAIM per option
#    (team_options/<case>/scenario.toml: path_claim_message = "PATH_OPTIONS"), Method 2; and the
#    custody method, which now bids for at most 16 targets a second.
for spec in u2_t8:20 u4_t16:10 u8_t32:6 u16_t64:4 u32_t128:2; do
  d=${spec%%:*}; n=${spec##*:}
  $E --scenario $S/team_options/$d/scenario.toml --runs $n --methods cooperative --out $S/team_options/$d
done
for spec in u8_t32:6 u16_t64:4 u32_t128:2; do
  d=${spec%%:*}; n=${spec##*:}
  $E --scenario $S/team_options/$d/scenario.toml --runs $n --methods custody --out $S/team_options/custody_$d
done

# 3. A radio range that disconnects the team (default experiment, 30 paired seeds).
for r in 150 300; do
  $E --runs 30 --methods cooperative --range-m $r --out $S/range$r
done

# 4. The cost, quiet host: the default city over UAVs x targets, each sharing mode, and the
#    constant-density teams.
$B/python bench/scale.py --estimate-sharing periodic --uavs 2,4,8,16 --targets 5,32,128 --duration 0.5 --warmup 2
$B/python bench/scale.py --estimate-sharing event --uavs 2,4,8,16,32 --targets 5,32,128 --duration 0.5 --warmup 2
$B/python bench/scale.py --scenario $S/team/base.toml --constant-density --uavs 2,4,8,16,32 --targets-per-uav 4 --duration 1 --warmup 5
