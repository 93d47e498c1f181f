"""The steering controller's decisions on a calibration written by hand (no simulation)."""

import numpy as np
import pytest

from conro_mj.control.gait import Gait, JointWave
from conro_mj.control.steering import Calibration, Steering, wrap_deg


def _steering(rates, speed=0.1, limits=(-1.0, 1.0)):
    cal = Calibration((-1.0, -0.5, 0.0, 0.5, 1.0), rates, (speed,) * 5, (0.0,) * 5,
                      limits=limits)
    gait = Gait(1.0, {"a": {"yaw": JointWave(0.1)}}, "a")
    return Steering(gait, {1: "a"}, cal, goal=(1.0, 0.0)), cal


def test_the_command_asked_for_a_rate_is_the_nearest_in_the_table():
    _, cal = _steering((-20.0, -10.0, 0.0, 10.0, 20.0))
    assert cal.command_for(10.0) == pytest.approx(0.5)
    assert cal.command_for(-15.0) == pytest.approx(-0.75)
    assert cal.command_for(99.0) == pytest.approx(1.0)  # saturates
    _, one_way = _steering((5.0, 8.0, 10.0, 20.0, 30.0))  # turns left whatever it is told
    assert one_way.command_for(-5.0) == pytest.approx(-1.0)  # the slowest left turn


def test_commands_beyond_the_limits_are_never_chosen():
    _, cal = _steering((-20.0, -10.0, 0.0, 10.0, 20.0), limits=(-0.5, 1.0))
    assert cal.command_for(-20.0) == pytest.approx(-0.5)
    assert cal.turn_range_dps == pytest.approx((-10.0, 20.0))


def test_a_goal_is_turned_to_the_quicker_way_and_straight_on_from_inside_the_circle():
    s, _ = _steering((-5.0, -2.5, 0.0, 20.0, 40.0))  # left at 40 deg/s, right at 5
    # a goal 100 deg to the right: right takes 20 s, left (260 deg) 6.5 s
    to = 3.0 * np.array([np.cos(np.radians(-100)), np.sin(np.radians(-100))])
    assert s._way_round(to, -100.0, 0.0) == pytest.approx(260.0)
    # 30 deg to the right: 6 s right, 8.25 s left
    to = 3.0 * np.array([np.cos(np.radians(-30)), np.sin(np.radians(-30))])
    assert s._way_round(to, -30.0, 0.0) == pytest.approx(-30.0)
    # 0.1 m to the right, inside the right turn's circle (radius 1.15 m): the tight loop left
    assert s._way_round(np.array([0.0, -0.1]), -90.0, 0.0) == pytest.approx(270.0)
    # a robot that only turns left, a goal inside its left circle (radius 0.19 m): straight on
    left_only, _ = _steering((5.0, 8.0, 10.0, 20.0, 30.0))
    assert left_only._way_round(np.array([0.0, 0.1]), 90.0, 0.0) == 0.0
    assert left_only._way_round(np.array([0.0, 1.0]), 90.0, 0.0) == pytest.approx(90.0)
    assert wrap_deg(270.0) == -90.0
