"""The modules' inertial sensors and the host's delayed reports."""

import math

import mujoco
import numpy as np
import pytest

from conro_mj.physics.imu import Imu
from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.model import build_model
from conro_mj.sense.observe import Observer, report_delay


def _settled(n=2):
    sim = Sim(build_model(shapes.snake(n)))
    sim.settle(0.5)
    return sim


def test_at_rest_the_gyro_reads_its_small_bias_and_the_accelerometer_gravity():
    sim = _settled()
    imu = Imu(sim, [1, 2], seed=0)
    gyro, accel, attitude = imu.read()
    assert np.abs(gyro).max() < math.radians(0.5)  # bias 0.01 deg/s, noise ~0.02 deg/s
    assert accel[:, 2] == pytest.approx([9.81, 9.81], abs=0.05)  # belly-down: up is +z
    assert np.abs(accel[:, :2]).max() < 0.05
    assert attitude[:, 2, 2] == pytest.approx([1.0, 1.0], abs=1e-3)  # level


def test_the_gyro_reads_a_spin_about_the_vertical_and_the_attitude_turns_with_it():
    sim = _settled(1)
    imu = Imu(sim, [1], seed=3)
    _, _, before = imu.read()
    adr = sim.model.jnt_dofadr[0]  # the root's free joint: angular velocity in dofs 3..5
    sim.data.qvel[adr + 5] = 1.0  # rad/s about z (the module's own frame, upright)
    mujoco.mj_forward(sim.model, sim.data)
    gyro, _, _ = imu.read()
    assert gyro[0] == pytest.approx([0.0, 0.0, 1.0], abs=0.01)
    q = sim.data.qpos[3:7].copy()  # turn the body 30 degrees about z, as the spin would
    turn = np.zeros(4)
    mujoco.mju_axisAngle2Quat(turn, [0, 0, 1], math.radians(30))
    mujoco.mju_mulQuat(sim.data.qpos[3:7], turn, q)
    sim.data.time += 0.5
    mujoco.mj_forward(sim.model, sim.data)
    _, _, after = imu.read()
    x0, x1 = before[0, :, 0], after[0, :, 0]
    yaw = math.degrees(math.atan2(x1[1], x1[0]) - math.atan2(x0[1], x0[0]))
    assert (yaw + 180) % 360 - 180 == pytest.approx(30.0, abs=0.1)  # drift over 0.5 s: tiny


def test_same_seed_same_readings_other_seed_other_bias():
    a = Imu(_settled(), [1, 2], seed=5).read()[0]
    b = Imu(_settled(), [1, 2], seed=5).read()[0]
    c = Imu(_settled(), [1, 2], seed=6).read()[0]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_reports_take_the_host_cable_time_of_every_module():
    # a report: 24 bytes + 4 of frame + 2 of sender ID = 30 bytes of 10 bits at 9600 baud
    # (31.25 ms) and 1 ms in the firmware: 32.25 ms each
    assert report_delay(1) == 2  # 32.25 ms -> two 20 ms periods
    assert report_delay(6) == 10  # 193.5 ms
    assert report_delay(60) == 97  # 1.935 s
    assert mod.SENSOR_REPORT_BYTES == 24  # (the arithmetic above is for this size)


def test_the_host_sees_each_sample_report_delay_periods_late():
    sim = _settled(3)
    obs = Observer(sim, [1, 2, 3], seed=0)
    seen = []
    for _ in range(obs.delay + 5):
        o = obs.observe()
        seen.append((o.t, o.sampled))
        sim.step(sim.control_steps)
    t, sampled = seen[-1]
    assert t - sampled == pytest.approx(obs.delay * obs.period)
    assert seen[0] == (0.0, 0.0)  # before any report arrived: the first sample


def test_observations_are_the_hosts_own_copies_and_speeds_are_differences():
    sim = _settled(3)
    obs = Observer(sim, [1, 2, 3], seed=0)
    sim.set_targets({m: {"yaw": 0.3, "pitch": 0.0} for m in (1, 2, 3)})
    got = []
    for k in range(obs.delay + 6):
        o = obs.observe()
        got.append((o.angles.copy(), o))
        if k < obs.delay + 5:
            o.gyro[:] = 99.0  # a controller scribbling on what it was handed
            o.attitude[:] = 0.0
            o.angles[:] = 5.0
        sim.step(sim.control_steps)
    (_, last), (before, _) = got[-1], got[-2]
    assert np.abs(last.gyro).max() < 50 and last.attitude[:, 2, 2].min() > 0.5
    assert last.speeds == pytest.approx((last.angles - before) / obs.period)
    assert np.abs(last.speeds[:, 0]).max() > 0.1  # (the yaws were moving)
