"""MAVProxy module ``cooptrack_targets``: a cooptrack run's targets on MAVProxy's map.

    mavproxy.py --master udpin:127.0.0.1:14550 --map
    module load cooptrack_targets

MAVProxy's ``module load NAME`` imports ``MAVProxy.modules.mavproxy_NAME``, then ``NAME`` from
``sys.path``: this file is that top-level module (installed with the package). It is only the
shell: the frames MAVProxy receives go to :class:`tools.mavproxy_targets.TargetPicture`, and the
shapes it returns are drawn twice a second with the map module's slipmap objects. Commands:
``cooptrack_targets status``, ``cooptrack_targets scenario FILE`` (the run's camera, for the
footprints; default: the shipped scenario's) and ``cooptrack_targets clear``.
"""

from __future__ import annotations

import time

from MAVProxy.modules.lib import mp_module

from tools.mavproxy_targets import LAYER, WANTED_TYPES, CameraView, Label, TargetPicture, removed_keys

DRAW_PERIOD_S = 0.5
"""Wall seconds between two redraws of the map."""


def _default_camera() -> CameraView:
    from mission.scenario import load_scenario

    return CameraView.of_scenario(load_scenario(None))


class CooptrackTargetsModule(mp_module.MPModule):
    """Feeds :class:`TargetPicture` and draws it on every map module (``map``, ``map2``, ...)."""

    def __init__(self, mpstate, clock=time.monotonic) -> None:
        # multi_vehicle: MAVProxy passes the other systems' messages only to such modules
        super().__init__(mpstate, "cooptrack_targets", "cooptrack targets on the map", multi_vehicle=True)
        self.clock = clock
        self.picture = TargetPicture(_default_camera())
        self.drawn: set[str] = set()
        self._next_draw_s = 0.0
        self.add_command("cooptrack_targets", self.cmd_targets, "cooptrack targets on the map",
                         ["status", "clear", "scenario (FILENAME)"])

    def mavlink_packet(self, m) -> None:
        if m.get_type() in WANTED_TYPES:
            self.picture.on_frame(m.get_msgbuf(), self.clock())

    def idle_task(self) -> None:
        now_s = self.clock()
        if now_s >= self._next_draw_s:
            self._next_draw_s = now_s + DRAW_PERIOD_S
            self.draw(now_s)

    def draw(self, now_s: float) -> None:
        from MAVProxy.modules.mavproxy_map import mp_slipmap_util as slipmap_objects  # no wx needed

        shapes = self.picture.shapes(now_s)
        gone = removed_keys(self.drawn, shapes)
        for slipmap in self._slipmaps():
            for key in gone:
                slipmap.remove_object(key)
            for shape in shapes:
                if isinstance(shape, Label):
                    drawn = slipmap_objects.SlipLabel(shape.key, shape.point, shape.text, LAYER, shape.colour)
                else:
                    drawn = slipmap_objects.SlipPolygon(shape.key, list(shape.points), LAYER, shape.colour, 2,
                                                        showcircles=False)
                slipmap.add_object(drawn)
        self.drawn = {s.key for s in shapes}

    def cmd_targets(self, args: list[str]) -> None:
        usage = "usage: cooptrack_targets <status|clear|scenario FILE>"
        if args == ["status"]:
            print(self.picture.summary())
        elif args == ["clear"]:
            self.picture = TargetPicture(self.picture.camera, self.picture.timeout_s)
        elif len(args) == 2 and args[0] == "scenario":
            self._load_scenario(args[1])
        else:
            print(usage)

    def _load_scenario(self, path: str) -> None:
        from mission.scenario import ScenarioError, load_scenario

        try:
            self.picture.camera = CameraView.of_scenario(load_scenario(path))
        except (ScenarioError, OSError) as exc:
            print(f"cooptrack_targets: {exc}")
            return
        print(f"cooptrack_targets: camera of {path}")

    def unload(self) -> None:
        from MAVProxy.modules.mavproxy_map import mp_slipmap_util as slipmap_objects  # no wx needed

        for slipmap in self._slipmaps():
            slipmap.add_object(slipmap_objects.SlipClearLayer(LAYER))
        self.remove_command("cooptrack_targets")
        super().unload()

    def _slipmaps(self) -> list:
        """The slipmap of every map module loaded (``map``, ``map2``, ...; none without a display)."""
        maps = (getattr(module, "map", None) for module in self.module_matching("map*"))
        return [m for m in maps if m is not None]


def init(mpstate):
    """MAVProxy's entry point."""
    return CooptrackTargetsModule(mpstate)
