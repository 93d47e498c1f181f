"""The module's shape clears itself: over the whole range of both joints no two segments of
one module overlap (mujoco.mj_geomDistance between every pair of collision geoms, whatever
MuJoCo's parent-child filter would skip), and the collision geoms weigh what module.py says."""

import itertools

import mujoco
import numpy as np
import pytest

from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.model import COLLISION_GROUP, build_model

ALLOWED_OVERLAP = 0.0005  # m, the 0.5 mm


@pytest.fixture(scope="module")
def one_module():
    robot = build_model(shapes.snake(1))
    data = mujoco.MjData(robot.model)
    return robot, data


def _segment_geoms(robot, m):
    model = robot.model
    by_body = {b: seg for seg, b in robot.modules[m].body.items()}
    return [(by_body[int(model.geom_bodyid[g])], g) for g in range(model.ngeom)
            if model.geom_group[g] == COLLISION_GROUP and int(model.geom_bodyid[g]) in by_body]


def _deepest(robot, data, yaw, pitch):
    """The deepest overlap (m, > 0) between geoms of two different segments of the module."""
    h = robot.modules[1]
    data.qpos[h.qpos["yaw"]], data.qpos[h.qpos["pitch"]] = yaw, pitch
    mujoco.mj_forward(robot.model, data)
    geoms = _segment_geoms(robot, 1)
    worst, fromto = 0.0, np.zeros(6)
    for (sa, ga), (sb, gb) in itertools.combinations(geoms, 2):
        if sa != sb:
            d = mujoco.mj_geomDistance(robot.model, data, ga, gb, 0.01, fromto)
            worst = max(worst, -d)
    return worst


def test_no_two_segments_overlap_over_the_joint_range(one_module):
    robot, data = one_module
    angles = np.radians(np.linspace(-90.0, 90.0, 19))
    worst = max(_deepest(robot, data, y, p) for y in angles for p in angles)
    assert worst <= ALLOWED_OVERLAP


def test_the_sweep_finds_an_overlap_where_there_is_one(one_module):
    """The check itself: past the range (the cube turned 150 degrees into the body) it sees
    the overlap, so a shape that did not clear would fail the sweep."""
    robot, data = one_module
    assert _deepest(robot, data, np.radians(150.0), 0.0) > 0.005


def test_the_collision_geoms_weigh_the_module_and_its_segments(one_module):
    robot, _ = one_module
    model, h = robot.model, robot.modules[1]
    masses = {seg: float(model.body_mass[b]) for seg, b in h.body.items()}
    assert masses == pytest.approx({"passive": mod.PASSIVE_MASS, "body": mod.BODY_MASS,
                                    "active": mod.ACTIVE_MASS})
    assert sum(masses.values()) == pytest.approx(mod.MASS)
