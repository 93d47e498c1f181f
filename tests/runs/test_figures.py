"""One meaning per figure: `robot_length_m` is the footprint's longer side wherever it is
reported, and `cost_of_transport` is over the displacement, null unless the robot moved."""

import pytest

from conro_mj.control import gait
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.runs import atlas, pipeline


@pytest.fixture(scope="module")
def chain12():
    """A 12-module chain on its synthesized gait, which sidewinds (heading across it)."""
    return pipeline.walk(shapes.snake(12), seconds=0.4, settle_s=0.3,
                         gait_source="synthesized")


def test_a_sidewinding_chain_is_as_long_as_the_chain_not_as_wide(chain12):
    run = chain12
    across = pipeline.robot_extent(run.sensed.sim, run.mapping, run.gait, across=True)
    along = pipeline.robot_extent(run.sensed.sim, run.mapping, run.gait)
    assert along < 0.2 < across  # it does sidewind: the heading is across the chain
    assert run.robot_length_m > 0.8 * 12 * mod.LENGTH  # 12 modules long, not 0.030 m
    assert run.robot_length_m == run.walk.robot_length_m
    assert run.to_json()["robot_length_m"] == round(run.robot_length_m, 4)


def test_walk_atlas_and_scenarios_measure_the_length_with_one_function(chain12):
    run = chain12
    sim = run.sensed.sim
    one = pipeline.robot_length(sim, run.mapping, run.gait)  # what scenarios' segments use
    heading = gait.heading_vector(sim, next(m for m, r in run.mapping.items()
                                            if r == run.gait.heading_role),
                                  run.gait.heading_deg, run.gait.rolls)
    assert one == gait.footprint_length(sim, run.mapping, heading)
    assert one == pytest.approx(run.robot_length_m, rel=0.05)  # (0.4 s later)
    assert "robot_length_m" in atlas.COLUMNS and run.footprint_m == run.robot_length_m


def test_a_ring_that_does_not_move_its_length_has_no_cost_of_transport():
    run = pipeline.walk(shapes.loop(6), seconds=0.3, settle_s=0.3)
    w = run.walk
    assert w.mean_power_w > 0 and w.displacement_m < w.robot_length_m
    assert w.cost_of_transport is None and run.to_json()["cost_of_transport"] is None
    assert "did not move" in " ".join(pipeline.summary_lines(run))


def test_the_cost_of_transport_of_a_walk_is_over_its_displacement():
    run = pipeline.walk(shapes.quadruped(), seconds=6.0)
    w = run.walk
    assert w.displacement_m >= w.robot_length_m and w.moved
    g = -mod.GRAVITY[2]
    assert w.cost_of_transport == pytest.approx(
        w.mean_power_w / (w.mass_kg * g * w.displacement_m / w.seconds), rel=1e-9)


def test_the_summary_says_when_discovery_missed_a_powered_module():
    """A module docked belly-up is not reached (its emitters meet the cube's): the walk
    drives the others and says so, not only in the JSON."""
    from conro_mj.robot.assembly import from_dict

    flipped = from_dict({"modules": [{"id": 1}, {"id": 2}, {"id": 3}],
                         "docks": [{"active": 1, "passive": 2, "port": 3},
                                   {"active": 3, "passive": 2, "port": 2,
                                    "orientation": "belly-up"}],
                         "host": {"module": 2, "port": 4}})
    run = pipeline.walk(flipped, seconds=0.2, settle_s=0.3)
    lines = pipeline.summary_lines(run)
    assert run.discovery.not_reached == [3] and lines[0].startswith("discovered 2 modules")
    assert lines[1].startswith("incomplete: powered but not reached: 3")
    whole = pipeline.summary_lines(pipeline.walk(shapes.snake(2), seconds=0.2, settle_s=0.3))
    assert not any(line.startswith("incomplete") for line in whole)
