"""Role-based gaits: wave maths, mapping-driven targets, locomotion metrics."""

import math

import pytest

from conro_mj.control import gait
from conro_mj.control.gait import Gait, JointWave, run_gait
from conro_mj.physics.sim import Sim
from conro_mj.robot import shapes
from conro_mj.robot.model import build_model


def test_joint_wave_and_ramp():
    w = JointWave(amplitude=0.5, offset=0.1, phase=0.25)
    assert w.at(0.0) == pytest.approx(0.6)
    assert w.at(0.5) == pytest.approx(-0.4)
    assert w.at(0.0, ramp=0.5) == pytest.approx(0.3)


def test_targets_follow_the_mapping_not_the_ids():
    g = Gait(1.0, {"a": {"pitch": JointWave(0, 0.3)}, "b": {"yaw": JointWave(0, -0.2)}},
             heading_role="a", ramp_s=0)
    assert g.targets(0.0, {5: "a", 9: "b"}) == {5: {"yaw": 0.0, "pitch": 0.3},
                                                9: {"yaw": -0.2, "pitch": 0.0}}
    assert g.targets(0.0, {5: "b", 9: "a"})[9]["pitch"] == 0.3


def test_still_gait_goes_nowhere_and_costs_little():
    robot = build_model(shapes.snake(3))
    sim = Sim(robot)
    sim.settle(0.5)
    g = Gait(1.0, {}, heading_role="head")
    r = run_gait(sim, g, {1: "tail", 2: "mid", 3: "head"}, 1.0)
    assert abs(r.distance_m) < 1e-3 and not r.tipped
    assert r.mean_power_w < 0.01
    assert len(r.com_path) == len(r.times) == 11  # start + every 0.1 s
    assert r.max_lateral_m < 1e-3


def test_heading_role_must_be_mapped():
    sim = Sim(build_model(shapes.snake(2)))
    with pytest.raises(ValueError, match="heading role 'head'"):
        run_gait(sim, Gait(1.0, {}, heading_role="head"), {1: "a", 2: "b"}, 0.1)


def test_caterpillar_wave_moves_along_the_heading():
    robot = build_model(shapes.snake(4))
    sim = Sim(robot)
    sim.settle(0.5)
    roles = {f"s{k}": {"pitch": JointWave(math.radians(50), 0, -0.25 * k)} for k in range(4)}
    r = run_gait(sim, Gait(0.6, roles, heading_role="s3"), {k + 1: f"s{k}" for k in range(4)},
                 3.0)
    assert r.distance_m > 0.1 and r.heading_error_deg < 20 and not r.tipped
    assert r.mean_power_w > 0
    # the cost of transport is power over m g v: four 115 g modules
    assert r.mass_kg == pytest.approx(4 * 0.115, rel=0.05)
    assert r.cost_of_transport_over(r.displacement_m) == pytest.approx(
        r.mean_power_w / (r.mass_kg * 9.81 * r.displacement_m / r.seconds), rel=1e-3)
    assert r.cost_of_transport_over(-0.1) == math.inf
    # 0.16 m in 3 s is less than its own 0.43 m: it did not move, so it has no cost
    assert r.robot_length_m == pytest.approx(4 * 0.108, rel=0.1)
    assert r.displacement_m < r.robot_length_m and not r.moved
    assert r.cost_of_transport is None


def test_the_cost_of_transport_is_over_the_displacement_and_none_without_moving():
    # a robot of 1 kg at 1 W that went 2 m in 10 s, 1 m long: 1 / (9.81 * 0.2)
    assert gait.transport_cost(1.0, 1.0, 2.0, 10.0, 1.0) == pytest.approx(1 / (9.81 * 0.2))
    assert gait.transport_cost(1.0, 1.0, 0.99, 10.0, 1.0) is None  # under its own length
    assert gait.transport_cost(1.0, 1.0, 1e-4, 10.0, 0.3) is None  # a ring rocking in place
    assert gait.moved(0.3, 0.3) and not gait.moved(0.29, 0.3) and not gait.moved(1.0, 0.0)


def test_control_hook_sees_the_commanded_clipped_targets():
    robot = build_model(shapes.snake(2))
    sim = Sim(robot)
    g = Gait(1.0, {"a": {"pitch": JointWave(math.radians(80), math.radians(40))}},
             heading_role="a", ramp_s=0)  # reaches 120 deg: clipped to the 90 deg range
    seen = []

    def hook(s, t, targets):
        h = robot.modules[1]
        seen.append((targets[1]["pitch"], s.targets()[h.actuator["pitch"]]))

    run_gait(sim, g, {1: "a", 2: "b"}, 0.5, on_control=hook)
    assert all(a == b for a, b in seen)
    assert max(a for a, _ in seen) == pytest.approx(math.radians(90))


@pytest.mark.parametrize("name", ["hexapod", "loop8", "quadruped", "snake6", "snake8"])
def test_live_commands_agree_with_gait_targets(name):
    """run_gait commands from wave_arrays (vectorised); Gait.targets is the readable form.
    Every command actually sent in a run equals Gait.targets at that time, clipped to the
    joint range."""
    from conro_mj.control import catalog as cat
    from conro_mj.robot import module as mod

    spec = cat.find(cat.load_catalog(), name)
    sim = Sim(build_model(spec.assembly))
    seen = []
    run_gait(sim, spec.gait, spec.roles, 1.5,
             on_control=lambda s, t, targets: seen.append((t, dict(targets))))
    assert len(seen) == round(1.5 / mod.SERVO_COMMAND_PERIOD)
    for t, sent in seen[::5]:
        want = spec.gait.targets(t, spec.roles)
        for m, joints in want.items():
            for j, angle in joints.items():
                lo, hi = mod.joint_range(j)
                assert sent[m][j] == pytest.approx(min(hi, max(lo, angle)), abs=1e-12)


def test_a_reversed_gait_plays_the_same_waves_backwards_in_time():
    """Each joint's swing about its offset at t is the mirror of the original's at -t (a
    sine played backwards): the wave order reverses, nothing else changes."""
    g = Gait(0.8, {"a": {"yaw": JointWave(0.4, 0.1, 0.15), "pitch": JointWave(0.3, -0.2, 0.7)},
                   "b": {"pitch": JointWave(0.5, 0.0, 0.4)}}, heading_role="a", heading_deg=30.0,
             ramp_s=0)
    back = gait.reversed_gait(g)
    assert (back.period, back.heading_role, back.heading_deg, back.ramp_s, back.rolls) == (
        0.8, "a", 30.0, 0, False)
    mapping = {1: "a", 2: "b"}
    for t in (0.0, 0.13, 0.5, 1.37):
        ahead, behind = back.targets(t, mapping), g.targets(-t, mapping)
        for m, role in mapping.items():
            for j, w in g.roles[role].items():
                assert ahead[m][j] - w.offset == pytest.approx(-(behind[m][j] - w.offset))
    twice = gait.reversed_gait(back).roles  # back where it started, to rounding
    assert all(twice[r][j].phase == pytest.approx(w.phase) for r, ws in g.roles.items()
               for j, w in ws.items())
