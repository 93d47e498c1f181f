"""Leaving a dropped part behind: the heading away from it, and the choice of backing away
(pure decisions on hand-written calibrations; the scenario runs are in test_reconfigure)."""

import pytest

from conro_mj.control import catalog as cat
from conro_mj.control.gait import Gait, JointWave, reversed_gait
from conro_mj.control.steering import COMMANDS, Calibration
from conro_mj.runs.leave import BACK_AWAY_BEYOND_DEG, BACK_AWAY_SPEED, away_gait, away_heading

GAIT = Gait(0.5, {"a": {"yaw": JointWave(0.3, 0.0, 0.25)}}, "a")


def _bench(travel_ahead, travel_behind, speed_behind, limits_behind=(-1.0, 1.0)):
    """A bench that calibrates the gait (0.1 m/s, travelling `travel_ahead` deg) and the gait
    played backwards (upright over `limits_behind`); it counts the runs."""
    made = []

    def calibrate(g):
        made.append(g)
        back = g == reversed_gait(GAIT)
        travel, speed = (travel_behind, speed_behind) if back else (travel_ahead, 0.1)
        n = len(COMMANDS)
        return Calibration(COMMANDS, (0.0,) * n, (speed,) * n, (travel,) * n,
                           limits=limits_behind if back else (-1.0, 1.0))

    return calibrate, made


@pytest.mark.parametrize("off, backs", [(BACK_AWAY_BEYOND_DEG - 5.0, False),
                                         (BACK_AWAY_BEYOND_DEG + 5.0, True)])
def test_backing_away_is_tried_only_beyond_the_angle(off, backs):
    """Within BACK_AWAY_BEYOND_DEG of where the gait goes the robot walks forwards and the
    bench runs once; beyond it, the gait played backwards (here nearer the way) is taken."""
    calibrate, made = _bench(10.0, 190.0, 0.1)
    gait, cal, backwards = away_gait(GAIT, 10.0 + off, calibrate)
    assert backwards == backs and len(made) == 1 + backs
    assert gait == (reversed_gait(GAIT) if backs else GAIT)
    assert cal.travel(0.0) == (190.0 if backs else 10.0)


def test_a_way_behind_is_backed_away_when_the_gait_backwards_goes_nearer_and_fast_enough():
    calibrate, made = _bench(0.0, 175.0, BACK_AWAY_SPEED * 0.1 + 1e-6)
    gait, cal, backwards = away_gait(GAIT, 150.0, calibrate)
    assert backwards and gait == reversed_gait(GAIT) and cal.travel(0.0) == 175.0
    assert len(made) == 2


@pytest.mark.parametrize("travel_behind, speed_behind, limits", [
    (175.0, BACK_AWAY_SPEED * 0.1 - 1e-6, (-1.0, 1.0)),  # too slow
    (-20.0, 0.1, (-1.0, 1.0)),  # goes further from the way than forwards (170 deg off)
    (175.0, 0.1, (0.0, 0.0)),  # tipped on the bench at the straight command
    (175.0, 0.1, (0.0, 1.0)),  # tipped turning right: it could not steer both ways
])
def test_a_way_behind_is_walked_forwards_when_backwards_is_no_better(travel_behind,
                                                                      speed_behind, limits):
    calibrate, _ = _bench(0.0, travel_behind, speed_behind, limits)
    gait, _, backwards = away_gait(GAIT, 150.0, calibrate)
    assert gait == GAIT and not backwards


def test_the_way_away_from_a_leg_mirrors_with_the_leg():
    """The quadruped's front legs (modules 3 and 9, on ports 2 and 4 of module 7) are mirror
    images: the headings away from them are each other's negatives, and point backwards and
    to the other side (the legs are at the front)."""
    entry = cat.find(cat.load_catalog(), "quadruped")
    config = entry.assembly.configuration()
    down = {}
    ways = {}
    for leg in (3, 9):
        mapping = {m: r for m, r in entry.roles.items() if m != leg}
        ways[leg] = away_heading(config, entry.gait, mapping, {leg}, down)
    assert ways[3] == pytest.approx(-ways[9], abs=1e-9)
    # leg 3 is on port 2, the +y face: away is to -y (right) and back
    assert -180.0 < ways[3] < -90.0
