"""The controller interface: the open-loop gait as a controller, a user's own, bad targets."""

import numpy as np
import pytest

from conro_mj.control.controller import Controller, GaitController
from conro_mj.control.gait import run_controller, run_gait
from conro_mj.robot import shapes
from conro_mj.runs import pipeline
from conro_mj.sense.observe import Observer


def _ready(assembly, seed=3):
    sensed = pipeline.sense(assembly, seed=seed)
    found = pipeline.discover_links(sensed)
    gait, mapping, _ = pipeline.choose_gait(found, pipeline.identify(found))
    ref = next(m for m, r in mapping.items() if r == gait.heading_role)
    return sensed.sim, gait, mapping, (ref, gait.heading_deg, gait.rolls)


def test_the_open_loop_gait_as_a_controller_is_the_same_run_as_run_gait():
    sim, gait, mapping, heading = _ready(shapes.quadruped())
    a = run_gait(sim, gait, mapping, 2.0)
    sim, gait, mapping, heading = _ready(shapes.quadruped())
    b = run_controller(sim, GaitController(gait, mapping), Observer(sim, list(mapping)),
                       mapping, 2.0, heading)
    assert np.array_equal(a.com_path, b.com_path) and a.distance_m == b.distance_m
    assert a.distance_m > 0.1  # (it walked: the comparison is not of two still robots)


class HoldStill:
    """A user's controller: every joint held where it was at the start."""

    def start(self, obs):
        self.hold = obs.angles.copy()

    def act(self, obs):
        return self.hold

    @property
    def done(self):
        return False


def test_a_users_controller_runs_and_its_targets_are_obeyed():
    assert isinstance(HoldStill(), Controller)
    sim, gait, mapping, heading = _ready(shapes.quadruped())
    w = run_controller(sim, HoldStill(), Observer(sim, list(mapping)), mapping, 2.0, heading)
    assert w.displacement_m < 0.005 and not w.tipped
    sim, gait, mapping, heading = _ready(shapes.quadruped())
    w = run_controller(sim, GaitController(gait, mapping), Observer(sim, list(mapping)),
                       mapping, 2.0, heading)
    assert w.displacement_m > 0.1


class Wrong(HoldStill):
    def act(self, obs):
        return np.zeros(3)


class Transposed(HoldStill):
    def act(self, obs):
        return self.hold.T  # (2, n): the right size, the wrong shape


class NotFinite(HoldStill):
    def act(self, obs):
        out = self.hold.copy()
        out[1, 0] = np.nan
        return out


class Stops(HoldStill):
    def __init__(self):
        self.calls = 0

    def act(self, obs):
        self.calls += 1
        return self.hold

    @property
    def done(self):
        return self.calls >= 5


def test_targets_of_the_wrong_shape_are_refused_and_done_ends_the_run():
    for bad, says in ((Wrong(), "shape"), (Transposed(), r"shape \(2, 3\)"),
                      (NotFinite(), r"not finite at t = 0.00 s, for modules \[\d\]")):
        sim, _, mapping, heading = _ready(shapes.snake(3))
        with pytest.raises(ValueError, match=says):
            run_controller(sim, bad, Observer(sim, list(mapping)), mapping, 1.0, heading)
    sim, _, mapping, heading = _ready(shapes.snake(3))
    w = run_controller(sim, Stops(), Observer(sim, list(mapping)), mapping, 10.0, heading)
    assert w.seconds == pytest.approx(5 * sim.control_steps * sim.model.opt.timestep)


def test_a_walk_is_steered_or_driven_by_a_controller_not_both():
    from conro_mj.errors import InputError
    from conro_mj.runs.steer import Command

    with pytest.raises(InputError, match="not both"):
        pipeline.walk(shapes.quadruped(), 1.0, steer=Command(10.0), controller=HoldStill())
