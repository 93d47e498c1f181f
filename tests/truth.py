"""The simulator's truth hidden from control code: the plan (the assembly a robot was built
from), the layout of docks and welds, which modules have power and whose latch is closed.

Inside `hidden_truth()` reading any of these raises AssertionError, naming the reader, unless
the code reading it is the physics, the model builder, the World of a run
(`conro_mj.runs.world`) that feeds the firmware what its hardware senses, or the recorder
(which only reports). The firmware and discovery (`conro_mj.sense`) are not let through:
they hear only what the world hands them. So a test that passes inside it shows that
control, discovery, identification and the run's reactions use only what modules sense.
"""

from __future__ import annotations

import contextlib
import sys

from conro_mj.physics import latches
from conro_mj.physics.sim import Sim
from conro_mj.robot.model import Robot

ALLOWED = ("conro_mj.physics.", "conro_mj.robot.", "conro_mj.runs.world", "conro_mj.runs.record")
# building and settling the scene is the world's too (pipeline.sense, which World calls)
WORLD_FUNCTIONS = {"conro_mj.runs.pipeline": {"sense", "perturb_start"}}


_MISSING = object()
_PASSING = ("dataclasses", "copy", __name__)  # machinery between the reader and the read


def _check(what: str) -> None:
    frame = sys._getframe(2)
    while frame.f_globals.get("__name__") in _PASSING:
        frame = frame.f_back
    module = frame.f_globals.get("__name__", "?")
    if not (module.startswith(ALLOWED)
            or frame.f_code.co_name in WORLD_FUNCTIONS.get(module, ())):
        raise AssertionError(f"{module}.{frame.f_code.co_name} read {what}, the simulator's "
                             "truth")


def _guarded(name: str, what: str) -> property:
    """A class attribute that checks who reads it; the value stays in the instance's dict."""

    def get(self):
        _check(what)
        return self.__dict__[name]

    def put(self, value):
        self.__dict__[name] = value

    return property(get, put)


@contextlib.contextmanager
def hidden_truth():
    """Within the block: Robot.assembly, Robot.layout, Sim.unpowered and latches.latched
    check their readers, for objects made before the block as for those made in it."""
    moved = []
    for cls, name, what in ((Robot, "assembly", "the plan"), (Robot, "layout", "the layout"),
                            (Sim, "unpowered", "which modules have power")):
        moved.append((cls, name, cls.__dict__.get(name, _MISSING)))
        setattr(cls, name, _guarded(name, what))
    real = latches.latched

    def latched(robot):
        _check("whose latch is closed")
        return real(robot)

    latches.latched = latched
    try:
        yield
    finally:
        latches.latched = real
        for cls, name, before in moved:
            if before is _MISSING:
                delattr(cls, name)
            else:
                setattr(cls, name, before)
