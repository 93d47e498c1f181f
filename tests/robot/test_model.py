"""MJCF generation: mass, coincident dock faces, saved XML, structure-only body tree."""

import dataclasses
import math
import random
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Assembly, AssemblyError, from_dict
from conro_mj.robot.model import build_model
from tests.strategies import random_trees

FACE_TOLERANCE = 1e-4  # m
NORMAL_TOLERANCE_DEG = 0.5


def dock_face_errors(robot, data):
    """(centre distance, normal angle from opposite in deg) for every dock in the plan."""
    out = []
    for d in robot.assembly.docks:
        a, b = robot.modules[d.active], robot.modules[d.passive]
        sa, sb = a.port_site[1], b.port_site[d.port]
        dist = np.linalg.norm(data.site_xpos[sa] - data.site_xpos[sb])
        na = data.site_xmat[sa].reshape(3, 3)[:, 0]
        nb = data.site_xmat[sb].reshape(3, 3)[:, 0]
        angle = math.degrees(math.acos(np.clip(-(na @ nb), -1, 1)))
        out.append((dist, angle))
    return out


def robot_mass(robot):
    return sum(robot.model.body_mass[b] for h in robot.modules.values() for b in h.body.values())


@pytest.mark.parametrize("name", sorted(shapes.BUILDERS))
def test_builders_mass_and_faces(name):
    robot = build_model(shapes.BUILDERS[name]())
    assert robot_mass(robot) == pytest.approx(mod.MASS * len(robot.modules), abs=1e-9)
    sim = Sim(robot)
    for dist, angle in dock_face_errors(robot, sim.data):
        assert dist < FACE_TOLERANCE and angle < NORMAL_TOLERANCE_DEG


def test_loops_become_welds_and_hold():
    for n in (6, 8):
        robot = build_model(shapes.loop(n))
        assert len(robot.welds) == 1 and robot.model.neq == 1
        sim = Sim(robot)
        sim.settle(2.0)
        for dist, angle in dock_face_errors(robot, sim.data):
            assert dist < 1e-3 and angle < 2.0  # a weld is soft, but holds within 1 mm


@pytest.mark.parametrize("name", ["quadruped", "loop6"])
def test_saved_xml_loads_in_plain_mujoco(tmp_path, name):
    robot = build_model(shapes.BUILDERS[name]())
    path = robot.save(tmp_path / "out" / "robot.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    assert (model.nbody, model.nq, model.nu) == (robot.model.nbody, robot.model.nq, robot.model.nu)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    np.testing.assert_allclose(data.qpos, robot.init_qpos)
    np.testing.assert_allclose(data.act, robot.init_act)
    np.testing.assert_allclose(robot.model.key_qpos[0], robot.init_qpos)
    mujoco.mj_step(model, data, 100)
    assert np.isfinite(data.qpos).all()


@pytest.mark.parametrize("name", ["quadruped", "loop6"])
def test_saved_xml_loads_back_into_pymjcf_as_it_is(tmp_path, name):
    from dm_control import mjcf

    robot = build_model(shapes.BUILDERS[name]())
    path = robot.save(tmp_path / "robot.xml")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "active.stl", "body.stl", "passive.stl", "robot.xml"]
    root = mjcf.from_path(str(path))  # no escape_separators needed
    physics = mjcf.Physics.from_mjcf_model(root)
    m = physics.model.ptr
    assert (m.nbody, m.nq, m.nu, m.neq, m.nkey) == (
        robot.model.nbody, robot.model.nq, robot.model.nu, robot.model.neq, 1)
    # the same model: from the init keyframe, 100 steps end in the same state
    mine, theirs = mujoco.MjData(robot.model), mujoco.MjData(m)
    for model, data in ((robot.model, mine), (m, theirs)):
        mujoco.mj_resetDataKeyframe(model, data, 0)
        mujoco.mj_step(model, data, 100)
    np.testing.assert_allclose(theirs.qpos, mine.qpos, atol=1e-9)


def test_root_at_centre_of_snake():
    robot = build_model(shapes.snake(9))
    assert robot.root == 5
    depth = max(name.count("/") for name in
                (robot.model.body(i).name for i in range(robot.model.nbody)))
    assert depth <= 6  # 4 modules each way, not 8


def relabelled_quadruped(seed):
    """The Fig. 9 quadruped with other IDs and its file entries shuffled."""
    rng = random.Random(seed)
    new = rng.sample(range(20, 90), 6)
    ren = dict(zip((2, 7, 3, 9, 1, 5), new, strict=True))
    d = shapes.quadruped().to_json()
    d["modules"] = [{"id": ren[m["id"]]} for m in d["modules"]]
    d["docks"] = [dict(k, active=ren[k["active"]], passive=ren[k["passive"]]) for k in d["docks"]]
    d["host"]["module"] = ren[d["host"]["module"]]
    rng.shuffle(d["modules"])
    rng.shuffle(d["docks"])
    return from_dict(d), ren


def simulate(robot, ids_in_role_order, seconds=0.5):
    sim = Sim(robot)
    states = []
    for k in range(int(seconds / 0.05)):
        sim.set_targets({m: {"pitch": 0.3 * math.sin(k + i), "yaw": 0.2}
                         for i, m in enumerate(ids_in_role_order)})
        sim.run(0.05)
        states.append(np.concatenate([sim.data.xpos[robot.modules[m].body["body"]]
                                      for m in ids_in_role_order]))
    return np.array(states)


def test_other_ids_and_shuffled_file_simulate_identically():
    base = build_model(shapes.quadruped())
    roles = [2, 7, 3, 9, 1, 5]
    ref = simulate(base, roles)
    other, ren = relabelled_quadruped(seed=3)
    got = simulate(build_model(other), [ren[m] for m in roles])
    np.testing.assert_array_equal(got, ref)


def test_model_is_deterministic():
    a = simulate(build_model(shapes.hexapod()), list(range(1, 10)))
    b = simulate(build_model(shapes.hexapod()), list(range(1, 10)))
    np.testing.assert_array_equal(a, b)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_trees(max_modules=20))
def test_random_trees_build_weigh_coincide_and_settle(assembly: Assembly):
    robot = build_model(assembly)
    assert robot_mass(robot) == pytest.approx(mod.MASS * len(assembly.modules), abs=1e-9)
    sim = Sim(robot)
    for dist, angle in dock_face_errors(robot, sim.data):
        assert dist < FACE_TOLERANCE and angle < NORMAL_TOLERANCE_DEG
    sim.settle(2.0)
    assert sim.at_rest()
    assert sim.lowest_point() > -0.001
    assert sim.max_interpenetration() < 0.001


def test_meshes_are_reproducible(tmp_path):
    """scripts/make_meshes.py rebuilds assets/*.stl byte for byte."""
    root = Path(__file__).resolve().parents[2]
    subprocess.run([sys.executable, str(root / "scripts" / "make_meshes.py"), "--out",
                    str(tmp_path)], check=True, capture_output=True)
    for name in ("passive", "body", "active"):
        assert (tmp_path / f"{name}.stl").read_bytes() == (root / "assets" / f"{name}.stl"
                                                           ).read_bytes()


def model_arrays(robot):
    """The compiled model's numbers that decide the physics (names left out)."""
    m = robot.model
    return [m.body_parentid, m.body_pos, m.body_quat, m.body_mass, m.jnt_axis, m.jnt_pos,
            m.geom_size, m.geom_pos, m.eq_data, m.eq_obj1id, m.eq_obj2id, robot.init_qpos]


def relabelled_plan(assembly, seed, host):
    """The same plan with other IDs, shuffled modules and docks, the host where asked."""
    rng = random.Random(seed)
    new = dict(zip(assembly.ids, rng.sample(range(20, 90), len(assembly.ids)), strict=True))
    d = assembly.to_json()
    d["modules"] = [{"id": new[m["id"]]} for m in d["modules"]]
    d["docks"] = [dict(k, active=new[k["active"]], passive=new[k["passive"]]) for k in d["docks"]]
    d["joints"] = {str(new[int(m)]): a for m, a in d.get("joints", {}).items()}
    if host is None:
        d.pop("host", None)
    else:
        d["host"] = {"module": new[host[0]], "port": host[1]}
    rng.shuffle(d["modules"])
    rng.shuffle(d["docks"])
    return from_dict(d), new


@pytest.mark.parametrize("n, host, root", [(6, (4, 2), 4), (8, (3, 4), 3), (6, None, None)])
def test_loop_relabelled_shuffled_rehosted_builds_the_same_model(n, host, root):
    """A ring's body tree is rooted at the host cable's module (the lowest of the equivalent
    modules in the planned pose: every one, as the root is the one laid flat); without a
    host at the first module listed. Either way the compiled model is the same numbers."""
    base = build_model(shapes.loop(n))
    for seed in range(2):
        other, new = relabelled_plan(shapes.loop(n), seed, host)
        robot = build_model(other)
        if root is not None:
            assert robot.root == new[root]
        for a, b in zip(model_arrays(base), model_arrays(robot), strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("k", [1, 3, 4, 6])
def test_turned_ring_is_rooted_at_the_module_resting_lowest(k):
    """loop8 turned by k modules in its plane: the root (and so the soft loop weld next to
    it) is module 1 + k, resting where module 1 rests unturned; the model is the unturned one
    to rounding."""
    turned = build_model(dataclasses.replace(shapes.loop(8), euler_deg=(0.0, 45.0 * k, 0.0)))
    base = build_model(shapes.loop(8))
    assert turned.root == 1 + k and base.root == 1
    for a, b in zip(model_arrays(base)[:-1], model_arrays(turned)[:-1], strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    np.testing.assert_allclose(turned.init_qpos[:3], base.init_qpos[:3], atol=1e-9)


@pytest.mark.parametrize("spares, pair", [
    ([[0.0, 0.0, 0.02]], (2, 5)),  # on the robot
    ([[1.0, 0.0, 0.02], [1.05, 0.0, 0.02]], (5, 6)),  # on each other, away from the robot
])
def test_a_spare_module_that_overlaps_another_is_refused(spares, pair):
    plan = {"modules": [{"id": 1}, {"id": 2}], "docks": [{"active": 2, "passive": 1, "port": 3}],
            "host": {"module": 1, "port": 2},
            "spare": [{"id": 5 + k, "position": p} for k, p in enumerate(spares)]}
    with pytest.raises(AssemblyError, match=f"modules {pair[0]} and {pair[1]} overlap"):
        build_model(from_dict(plan))
    apart = dict(plan, spare=[{"id": 5 + k, "position": [1.0, 0.3 * k, 0.03]}
                              for k in range(len(spares))])
    assert len(build_model(from_dict(apart)).modules) == 2 + len(spares)


def test_a_long_chain_builds_and_saves_and_one_too_deep_for_mujoco_is_refused(tmp_path):
    """PyMJCF recurses through the nesting (a 200-chain passed Python's default limit, a
    RecursionError); MuJoCo's XML parser takes about 124 modules deep."""
    limit = sys.getrecursionlimit()
    robot = build_model(shapes.snake(200))
    assert robot.model.nu == 400 and robot.save(tmp_path / "r.xml").exists()
    assert sys.getrecursionlimit() == limit  # raised only while composing and writing
    with pytest.raises(AssemblyError, match="nests 125 modules deep"):
        build_model(shapes.snake(248))
