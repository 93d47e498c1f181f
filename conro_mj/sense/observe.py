"""What the host hears each control period: the driven modules' sensor reports.

Every module's firmware samples its servo potentiometers (joint angles and their rates) and
its inertial sensor (physics/imu.py) once per servo command and sends the host a report
(module.SENSOR_REPORT_BYTES). The reports of all driven modules share the host cable, so the
host's picture is as old as sending them takes (`report_delay`). This is the one place a
closed-loop controller's input comes from: it never sees the simulator.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from conro_mj.physics.imu import Imu
from conro_mj.robot import module as mod

__all__ = ["Observation", "Observer", "report_delay"]


@dataclass(frozen=True)
class Observation:
    """The modules' reports as the host has them at time `t` (gait time, s).

    Rows follow `modules`; columns of `angles` and `speeds` follow module.JOINTS.
    `sampled` is the gait time the reports were taken at (t less the report delay).
    `own_attitude` is each module's attitude as its own firmware has it, without the cable's
    delay: a controller that runs in the modules (control/rolling.py) uses row i for
    module i's joints only.
    """

    t: float
    sampled: float
    period: float  # s between observations (the servo command period)
    modules: tuple[int, ...]
    angles: np.ndarray  # (n, 2) rad
    speeds: np.ndarray  # (n, 2) rad/s: the host's difference of the last two reported angles
    gyro: np.ndarray  # (n, 3) rad/s, module frame
    accel: np.ndarray  # (n, 3) m/s^2, specific force in the module frame
    attitude: np.ndarray  # (n, 3, 3) module frame -> the sensor's level frame (yaw drifts)
    own_attitude: np.ndarray  # (n, 3, 3) the same, now: what each module reads of its own


def report_delay(n_modules: int, period: float = mod.IMU_PERIOD) -> int:
    """Control periods between a sample and the host having it: the time for n reports
    (each a frame with the sender's ID) over the host cable, rounded up."""
    frame = mod.SENSOR_REPORT_BYTES + mod.FRAME_OVERHEAD_BYTES + mod.ID_BYTES
    seconds = n_modules * (frame * mod.IR_BITS_PER_BYTE / mod.IR_BIT_RATE + mod.HOP_LATENCY)
    return max(1, math.ceil(seconds / period - 1e-9))


class Observer:
    """Samples the modules' sensors each control period and hands the host the reports that
    have arrived (report_delay periods late; before the first arrives, the first sample).
    Call `observe` once per control period: its clock counts the calls."""

    def __init__(self, sim, modules, seed=0):
        self.modules = tuple(modules)
        self._sim = sim
        handles = [sim.robot.modules[m] for m in self.modules]
        self._qpos = np.array([h.qpos[j] for h in handles for j in mod.JOINTS], dtype=int)
        self._imu = Imu(sim, self.modules, seed)
        self.period = sim.control_steps * sim.model.opt.timestep
        self.delay = report_delay(len(self.modules), self.period)
        self._queue: deque = deque()
        self._count = 0  # samples taken: the gait clock counts control periods

    def observe(self) -> Observation:
        """Take this period's sample and return what the host has now."""
        d, n = self._sim.data, len(self.modules)
        gyro, accel, attitude = self._imu.read()
        sample = (self._count * self.period, d.qpos[self._qpos].reshape(n, 2), gyro, accel,
                  attitude)
        self._count += 1
        self._queue.append(sample)
        if len(self._queue) > self.delay + 2:
            self._queue.popleft()
        k = max(0, len(self._queue) - 1 - self.delay)  # the report that has arrived
        sampled, angles, g, a, r = self._queue[k]
        # the host differences successive reported angles (speeds are not sent)
        speeds = ((angles - self._queue[k - 1][1]) / self.period if k > 0
                  else np.zeros_like(angles))
        return Observation(sample[0], sampled, self.period, self.modules, angles.copy(),
                           speeds, g.copy(), a.copy(), r.copy(), attitude.copy())
