"""Rings roll by their modules' attitudes (control/rolling.py), whatever their size."""

import math

import numpy as np
import pytest

from conro_mj.control.rolling import AMPLITUDE_DEG, PHASE_DEG, RingRoller
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.runs import pipeline


def test_a_synthesized_ring_of_seven_rolls_forward_by_feedback():
    run = pipeline.walk(shapes.loop(7), seconds=10.0, seed=1)
    assert run.gait_source == "synthesized" and run.gait.rolls
    diameters = run.walk.distance_m / (7 * mod.LENGTH / math.pi)
    assert diameters > 5.0 and not run.walk.tipped  # measured 42.0 in 10 s (mujoco 4.2.0)
    assert run.walk.validity.physical


def test_the_ring_rolls_the_other_way_when_told_and_not_at_all_held_still():
    class Still(RingRoller):
        def act(self, obs):
            ramp, closed, _ = self.parts(obs)
            return ramp * closed  # the closed ring's bend, no feedback

    for controller, sign in ((RingRoller(7, sense=-1.0), -1), (Still(7), 0)):
        run = pipeline.walk(shapes.loop(7), seconds=10.0, seed=1, controller=controller)
        d = run.walk.distance_m / (7 * mod.LENGTH / math.pi)
        if sign:
            assert d < -5.0
        else:
            assert abs(d) < 0.5


def test_each_module_bends_by_its_own_attitude_only():
    r = RingRoller(6)

    class Obs:  # six modules, each turned a different way about its pitch axis
        t = 5.0
        modules = tuple(range(6))

    angles = np.radians([0, 30, 60, 90, 120, 150])
    att = np.zeros((6, 3, 3))
    for k, a in enumerate(angles):  # module x in the x-z plane, pitch axis y = world y
        att[k] = [[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]]
    Obs.own_attitude = att
    r.start(Obs)
    out = r.act(Obs)
    # forward is y x up = +x; alpha = the angle of x from forward towards up
    want = -2 * math.pi / 6 + math.radians(AMPLITUDE_DEG) * np.sin(
        2 * angles + math.radians(PHASE_DEG))
    assert out[:, 1] == pytest.approx(want) and not out[:, 0].any()
