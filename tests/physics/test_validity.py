"""The validity report against oracles computed step by step from MjData itself: the
contact list's distances, the joints' angles and ranges, the welded faces' poses."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from conro_mj.physics.sim import Sim
from conro_mj.physics.validity import VALIDITY_KEYS, Validity
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Spare
from conro_mj.robot.model import build_model


def _oracle_step(sim: Sim, worst: dict) -> None:
    """One physics step, then the worst cases from what MuJoCo computed in it."""
    sim.step(1)
    m, d = sim.model, sim.data
    owner = sim.robot.module_of_body()[m.geom_bodyid]
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    for c in d.contact[:d.ncon] if d.ncon else []:
        g1, g2 = c.geom
        key = "floor" if floor in (g1, g2) else "modules"
        assert key == "floor" or (owner[g1] >= 0 and owner[g2] >= 0)
        worst[key] = max(worst[key], -1000.0 * c.dist)
    for h in sim.robot.modules.values():
        for j in mod.JOINTS:
            lo, hi = m.jnt_range[h.joint[j]]
            q = d.qpos[h.qpos[j]]
            worst["limit"] = max(worst["limit"], math.degrees(max(lo - q, q - hi)))


def _run_with_oracle(sim: Sim, steps: int) -> dict:
    worst = {"floor": 0.0, "modules": 0.0, "limit": 0.0}
    for _ in range(steps):
        _oracle_step(sim, worst)
    return worst


def test_a_spare_dropped_on_a_snake_is_measured_as_the_contacts_say():
    a = dataclasses.replace(shapes.snake(3), spare=(Spare(9, (0.0, 0.0, 0.05)),))
    sim = Sim(build_model(a))
    worst = _run_with_oracle(sim, 300)
    v = sim.validity()
    assert worst["modules"] > 0.1  # it landed: the case tests something
    assert v.max_module_penetration_mm == pytest.approx(worst["modules"], abs=1e-9)
    assert v.max_floor_penetration_mm == pytest.approx(worst["floor"], abs=1e-9)
    assert v.max_floor_penetration_mm != pytest.approx(v.max_module_penetration_mm)


def test_joint_overshoot_is_the_worst_excursion_past_the_range():
    sim = Sim(build_model(shapes.snake(2)))
    sim.set_targets({2: {"pitch": 9.0}})  # towards the end stop at full torque
    h = sim.robot.modules[2]
    sim.data.qvel[h.dof["pitch"]] = 30.0  # rad/s: it hits the stop hard
    worst = _run_with_oracle(sim, 400)
    v = sim.validity()
    assert worst["limit"] > 0.01
    assert v.max_joint_overshoot_deg == pytest.approx(worst["limit"], rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("stretch", [7, 40, 97])
def test_stretches_stepped_in_c_miss_no_step(stretch):
    """The oracle steps one at a time; Sim steps whole stretches (longer or shorter than the
    sensors' history) in C and reads each step back from the history."""
    a = dataclasses.replace(shapes.snake(3), spare=(Spare(9, (0.0, 0.0, 0.05)),))
    by_one, whole = Sim(build_model(a)), Sim(build_model(a))
    times = -(-320 // stretch)  # the spare has landed by 300 steps
    worst = _run_with_oracle(by_one, times * stretch)
    for _ in range(times):
        whole.step(stretch)
    v = whole.validity()
    assert worst["modules"] > 0.1
    assert v == by_one.validity()
    assert v.max_module_penetration_mm == pytest.approx(worst["modules"], abs=1e-9)
    assert np.array_equal(whole.data.qpos, by_one.data.qpos)  # the same steps


def test_weld_figures_are_the_welded_faces_gap_and_turn():
    a = shapes.loop(6)
    sim = Sim(build_model(a))
    e = sim.robot.layout.welds[0]
    su = sim.robot.modules[e.u].port_site[e.port_u]
    sv = sim.robot.modules[e.v].port_site[e.port_v]
    gap = angle = 0.0
    for _ in range(400):
        sim.step(1)
        mujoco.mj_forward(sim.model, sim.data)
        d = sim.data
        gap = max(gap, 1000.0 * float(np.linalg.norm(d.site_xpos[su] - d.site_xpos[sv])))
        nu, nv = d.site_xmat[su].reshape(3, 3)[:, 0], d.site_xmat[sv].reshape(3, 3)[:, 0]
        angle = max(angle, math.degrees(math.acos(min(1.0, -float(nu @ nv)))))
    v = sim.validity()
    assert gap > 1e-3 and angle > 1e-3  # the soft weld gives: the case tests something
    # the oracle sees each step's end state, the report each step's start state
    assert v.max_weld_gap_mm == pytest.approx(gap, rel=0.02, abs=1e-3)
    assert v.max_weld_angle_deg == pytest.approx(angle, rel=0.02, abs=1e-3)


@pytest.mark.parametrize("stretch", [7, 40, 97])
def test_a_welds_figures_stepped_in_stretches_are_those_of_single_steps(stretch):
    """The oracle folds MjData's own figures after each single step (the faces' sites, the
    weld's constraint rows: after mj_step both are of the step's start state, as the
    sensors' readings are); the report steps stretches and reads the weld sensors'
    histories."""
    one, whole = Sim(build_model(shapes.loop(6))), Sim(build_model(shapes.loop(6)))
    e = one.robot.layout.welds[0]
    su = one.robot.modules[e.u].port_site[e.port_u]
    sv = one.robot.modules[e.v].port_site[e.port_v]
    times = -(-400 // stretch)
    gap = turn = 0.0
    for _ in range(times * stretch):
        one.step(1)
        d = one.data
        gap = max(gap, float(np.linalg.norm(d.site_xpos[su] - d.site_xpos[sv])))
        assert d.ne == 6  # the weld's rows come first among the constraint rows
        turn = max(turn, float(np.linalg.norm(d.efc_pos[3:6])))
    for _ in range(times):
        whole.step(stretch)
    b = whole.validity()
    assert 1000.0 * gap > 1e-3 and math.degrees(2.0 * math.asin(turn)) > 1e-3
    assert b.max_weld_gap_mm == pytest.approx(1000.0 * gap, rel=1e-9)
    assert b.max_weld_angle_deg == pytest.approx(math.degrees(2.0 * math.asin(turn)), rel=1e-6)
    assert np.array_equal(one.data.qpos, whole.data.qpos)


def test_the_weld_turn_is_mujocos_rotational_residual():
    """MuJoCo's weld residual is neg(q2) q1 relpose (its vector part in efc_pos); for the
    second body's orientation q = neg(q1) q2 in the first's, that is neg(q) relpose."""
    from conro_mj.physics.sim import weld_turn

    rng = np.random.default_rng(0)
    for _ in range(20):
        q1, q2, rel = (v / np.linalg.norm(v) for v in rng.normal(size=(3, 4)))
        n1, n2, q, residual, tmp = (np.empty(4) for _ in range(5))
        mujoco.mju_negQuat(n1, q1)
        mujoco.mju_negQuat(n2, q2)
        mujoco.mju_mulQuat(q, n1, q2)
        mujoco.mju_mulQuat(tmp, n2, q1)
        mujoco.mju_mulQuat(residual, tmp, rel)
        assert weld_turn(q[None], rel)[0] == pytest.approx(np.linalg.norm(residual[1:]),
                                                           abs=1e-9)


def test_the_report_starts_afresh_and_carries_across_a_rebuild():
    a = dataclasses.replace(shapes.snake(3), spare=(Spare(9, (0.0, 0.0, 0.05)),))
    sim = Sim(build_model(a))
    sim.step(300)
    landed = sim.validity()
    assert landed.max_module_penetration_mm > 0
    sim.rebuild(sim.robot)  # the same scene composed again: the report goes on
    assert sim.validity() == landed
    sim.reset_validity()
    assert sim.validity() == Validity()
    sim.reset()
    assert sim.validity() == Validity()


def test_physical_holds_exactly_within_every_threshold():
    limits = {"max_floor_penetration_mm": mod.MAX_FLOOR_PENETRATION_MM,
              "max_module_penetration_mm": mod.MAX_MODULE_PENETRATION_MM,
              "max_joint_overshoot_deg": mod.MAX_JOINT_OVERSHOOT_DEG,
              "max_weld_gap_mm": mod.MAX_WELD_GAP_MM,
              "max_weld_angle_deg": mod.MAX_WELD_ANGLE_DEG}
    at = Validity(**limits)
    assert at.physical
    for key, value in limits.items():
        assert not dataclasses.replace(at, **{key: value * 1.01}).physical, key
    assert list(at.to_json()) == list(VALIDITY_KEYS)
    assert at.worst(Validity(max_weld_gap_mm=9.0)).max_weld_gap_mm == 9.0
