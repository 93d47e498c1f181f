"""Gait quality: legs found from the structure, figures from samples whose answer is known,
and the retuned quadruped carrying its body (issue 22's levels) in a short walk."""

import pytest

from conro_mj.control import catalog as cat
from conro_mj.robot import shapes
from conro_mj.runs import gait_quality as gq

CATALOG = cat.load_catalog()


def test_legs_are_the_leaves_and_their_feet_the_far_segments():
    legs, spine = gq.legs_and_spine(shapes.quadruped())
    assert sorted(legs) == [1, 3, 5, 9] and spine == [2, 7]
    assert set(legs.values()) == {"passive"}  # each leg docks with its active port
    legs, spine = gq.legs_and_spine(cat.find(CATALOG, "hexapod").assembly)
    assert len(legs) == 6 and len(spine) == 3
    assert gq.legs_and_spine(shapes.snake(5)) == ({}, [1, 2, 3, 4, 5])
    assert gq.legs_and_spine(shapes.loop(6))[0] == {}


def test_figures_over_whole_cycles_after_the_ramp():
    meter = gq.QualityMeter({1: "passive", 2: "passive"}, [3])
    period, ramp = 1.0, 0.5
    for k in range(250):  # 5 s at 50 Hz: four whole cycles after the ramp
        t = k * 0.02
        phase = ((t - ramp) % period) / period
        lift1 = 0.012 if phase < 0.5 else 0.0  # leg 1 lifts 12 mm every cycle
        lift2 = 0.004 if (t > ramp + 2.0 and phase < 0.5) else 0.0  # leg 2: not in cycle 1
        touching = k % 10 == 0  # the spine touches in 10% of the samples
        meter.samples.append((t, touching, 0.03 + (0.02 if t < ramp else 0.005 * phase),
                              [lift1, lift2]))
    f = meter.figures(period, ramp)
    assert f["cycles"] == 4
    assert f["min_lift_mm"][1] == pytest.approx(12.0)
    assert f["min_lift_mm"][2] == pytest.approx(0.0)  # a cycle without a lift counts
    assert f["clearance"] == pytest.approx(0.9)
    assert f["height_range_mm"] == pytest.approx(5.0 * 49 / 50, abs=0.11)  # the ramp's left out
    assert gq.shortfall(f["clearance"], 0.0, f["height_range_mm"]) == pytest.approx(1.0)
    assert gq.shortfall(0.95, 11.0, 14.0) == 0.0


def test_the_quadruped_carries_its_body_in_a_short_walk():
    """Issue 22's levels for the catalog quadruped, over 10 s from the catalog start."""
    q = gq.measure(cat.find(CATALOG, "quadruped").assembly, 10.0, CATALOG)
    assert q.validity.physical and not q.tipped
    assert q.cycles >= 5
    assert q.clearance >= gq.MIN_CLEARANCE
    assert min(q.min_lift_mm.values()) >= gq.MIN_LIFT_MM
    assert q.height_range_mm <= gq.MAX_HEIGHT_RANGE_MM
