"""Physical sanity: every builder's robot settles; servo limits; divergence is reported."""

import numpy as np
import pytest

from conro_mj.physics.sim import PhysicsDiverged, Sim
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.model import build_model


@pytest.mark.parametrize("name", sorted(shapes.BUILDERS))
def test_builders_settle_within_two_seconds(name):
    sim = Sim(build_model(shapes.BUILDERS[name]()))
    sim.settle(2.0)
    assert sim.at_rest()
    assert sim.lowest_point() > -0.001
    assert sim.max_interpenetration() < 0.001


def test_servo_slew_rate_and_torque_limit():
    robot = build_model(shapes.snake(3))
    sim = Sim(robot)
    a = robot.modules[2].actuator["pitch"]
    sim.set_targets({2: {"pitch": 1.5}})
    sim.step(1)
    assert sim.commands()[a] == pytest.approx(mod.SERVO_SPEED * mod.TIMESTEP)
    sim.step(10)  # the command moves at the servo speed, never faster
    assert sim.commands()[a] == pytest.approx(11 * mod.SERVO_SPEED * mod.TIMESTEP)
    sim.run(0.3)
    assert sim.commands()[a] == pytest.approx(1.5)  # reached, and held
    assert np.abs(sim.data.actuator_force).max() <= mod.SERVO_TORQUE + 1e-9
    sim.set_targets({2: {"pitch": 9.0}})  # clipped to the joint range
    assert sim.targets()[a] == pytest.approx(np.radians(mod.PITCH_RANGE_DEG[1]))
    sim.set_target_array(np.array([a]), np.array([-9.0]))
    assert sim.targets()[a] == pytest.approx(np.radians(mod.PITCH_RANGE_DEG[0]))
    sim.set_targets({2: {"pitch": 9.0}})
    sim.run(0.5)
    assert sim.commands()[a] == pytest.approx(np.radians(mod.PITCH_RANGE_DEG[1]))


def test_nan_is_detected_and_reported_with_the_time_it_happened():
    """MuJoCo resets the state (and the clock) when it meets a NaN: the message gives the
    time the steps started at, not the reset clock."""
    sim = Sim(build_model(shapes.snake(2)))
    sim.run(0.1)
    sim.data.qvel[0] = np.nan
    with pytest.raises(PhysicsDiverged, match=r"diverged in the steps from t=0\.100 s"):
        sim.step(5)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_position_fails_the_check_between_steps(bad):
    """What the last of n steps integrated is checked too (MuJoCo would see it only at the
    next step): a NaN or an infinity anywhere in qpos."""
    sim = Sim(build_model(shapes.snake(2)))
    sim.check()
    sim.data.qpos[-1] = bad
    with pytest.raises(PhysicsDiverged, match="NaN/Inf in state"):
        sim.check()


def test_reset_restores_initial_pose():
    robot = build_model(shapes.loop(6))
    sim = Sim(robot)
    sim.run(0.2)
    sim.reset()
    np.testing.assert_allclose(sim.data.qpos, robot.init_qpos)
    assert sim.time == 0.0


def test_zero_steps_do_nothing_and_reset_clears_the_meter():
    sim = Sim(build_model(shapes.snake(2)))
    sim.run(0.4 * mod.TIMESTEP)  # rounds to 0 steps
    assert sim.time == 0.0
    hs = [sim.robot.modules[m] for m in (1, 2)]
    sim.meter_power([h.actuator[j] for h in hs for j in mod.JOINTS])
    sim.set_targets({1: {"pitch": 0.5}})
    sim.run(0.2)
    assert sim.work > 0
    sim.reset()
    assert sim.work == 0.0
    sim.run(0.1)
    assert sim.work == 0.0  # metering stopped with the reset


def test_set_joint_angles_moves_joints_commands_and_targets():
    robot = build_model(shapes.snake(2))
    sim = Sim(robot)
    sim.set_joint_angles({2: {"yaw": 0.3}})
    h = robot.modules[2]
    assert sim.data.qpos[h.qpos["yaw"]] == 0.3
    assert sim.commands()[h.actuator["yaw"]] == 0.3 == sim.targets()[h.actuator["yaw"]]
