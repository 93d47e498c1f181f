"""The modules' inertial sensors: what each one's gyro and accelerometer read.

A sensor model, like the IR layer: it reads the simulated bodies' motion and returns what
the assumed part (module.py, "Inertial sensor") would report, with its noise and residual
bias. The gyro reads the body segment's angular rate in the module frame; the accelerometer
the specific force there (acceleration less gravity), its acceleration averaged over the
sample period as the part's low-pass filter does. The attitude is the part's own 6-axis
fusion (the MPU-6050's motion processor integrates the gyro at 200 Hz and holds the tilt to
the accelerometer): the true orientation, turned about the vertical by an unknown start yaw
and by the drift its residual z bias and rate noise integrate to (no compass: yaw drifts).
"""

from __future__ import annotations

import math

import numpy as np

from conro_mj.robot import module as mod

__all__ = ["Imu"]


class Imu:
    """The inertial sensors of `modules` (their order is the rows of every reading).

    `seed` draws each sensor's residual gyro bias and its noise; same seed, same readings.
    """

    def __init__(self, sim, modules, seed=0):
        self._sim = sim
        self._bodies = np.array([sim.robot.modules[m].body["body"] for m in modules], dtype=int)
        self._roots = sim.model.body_rootid[self._bodies]
        self._rng = np.random.default_rng(seed)
        n = len(self._bodies)
        self._bias = self._rng.normal(0.0, mod.GYRO_BIAS_SD, (n, 3))
        root_hz = math.sqrt(mod.IMU_BANDWIDTH_HZ)
        self._gyro_sd = mod.GYRO_NOISE_DENSITY * root_hz
        self._accel_sd = mod.ACCEL_NOISE_DENSITY * root_hz
        self._gravity = np.asarray(mod.GRAVITY, dtype=float)
        self._last = None  # (time, world velocity of each sensor) of the previous reading
        self._yaw = self._rng.uniform(-math.pi, math.pi, n)  # each part's arbitrary yaw zero
        self._yaw_walk_sd = mod.GYRO_NOISE_DENSITY  # rad/sqrt(s): the rate noise integrated

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gyro rad/s, accelerometer m/s^2), each (n, 3) in the module frames, and the
        attitude (n, 3, 3): module frame to the part's own level frame (z up), now."""
        d = self._sim.data
        rot = d.xmat[self._bodies].reshape(-1, 3, 3)
        omega = d.cvel[self._bodies, :3]  # world frame (MuJoCo's com-based velocity)
        lin = d.cvel[self._bodies, 3:] + np.cross(omega, d.xpos[self._bodies]
                                                  - d.subtree_com[self._roots])
        t = self._sim.time
        n = len(self._bodies)
        if self._last is None or t <= self._last[0]:
            accel = np.zeros_like(lin)  # the first reading: taken at rest
        else:
            dt = t - self._last[0]
            accel = (lin - self._last[1]) / dt
            self._yaw += self._bias[:, 2] * dt + self._rng.normal(
                0.0, self._yaw_walk_sd * math.sqrt(dt), n)
        self._last = (t, lin)
        c, s = np.cos(self._yaw), np.sin(self._yaw)
        turn = np.zeros((n, 3, 3))
        turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1] = c, -s, s, c
        turn[:, 2, 2] = 1.0
        attitude = turn @ rot
        gyro = np.einsum("nji,nj->ni", rot, omega) + self._bias
        force = np.einsum("nji,nj->ni", rot, accel - self._gravity)
        gyro += self._rng.normal(0.0, self._gyro_sd, (n, 3))
        force += self._rng.normal(0.0, self._accel_sd, (n, 3))
        return gyro, force, attitude
