"""Steering: any gait held to a heading or walked to a goal, from the modules' own sensors.

The heading estimate is the robot's turn since the start: every module's yaw from its
inertial sensor's attitude, relative to its start, averaged over the modules and over one
gait cycle so the gait's own sway cancels (HeadingEstimate). A turn command u in [-1, 1]
adds u * bias to every yaw joint's offset, the sign per module from the structure: a module
lying belly-up (its accelerometer at the start) turns the other way; the modules of a rolling
ring all one way. How much a command turns the robot, how fast it walks and at what angle to
its estimate it travels are a gait's `Calibration`.

Angles and positions are in the start frame: x along the gait's declared heading when the
gait starts, y to its left; degrees counter-clockwise.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from conro_mj.control.controller import GaitController
from conro_mj.control.gait import Gait
from conro_mj.sense.observe import Observation

__all__ = [
    "GOAL_RADIUS_M", "TURN_BIAS_DEG", "Calibration", "HeadingEstimate", "Steering", "calibrate",
    "wrap_deg",
]

# Control choices, not physical numbers (chosen on the quadruped and snake8 at friction 0.3):
TURN_BIAS_DEG = {False: 10.0, True: 3.0}  # the yaw bias of a full turn command: walker, ring
HEADING_TAU_S = 2.0  # s to correct a heading error (proportional part)
INTEGRAL_TAU_S = 8.0  # s, the slower integral part (removes a steady drift)
GOAL_RADIUS_M = 0.03  # the dead-reckoned goal counts as reached this close
CALIBRATION_S = 8.0  # s of each calibration run (the first gait cycle and ramp not measured)


def wrap_deg(a: float) -> float:
    """An angle in degrees brought into [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class Calibration:
    """How a gait responds to the turn command, measured on a test floor (`calibrate`).

    speed_mps: along the travel direction at u = 0; turn_speed_mps at |u| = 1.
    travel_deg: the travel direction less the heading estimate (start frame), at u = 0.
    turn_dps: heading rate per unit command (signed); drift_dps: the rate at u = 0.
    """

    speed_mps: float
    turn_speed_mps: float
    travel_deg: float
    turn_dps: float
    drift_dps: float

    def to_json(self) -> dict:
        return {k: round(v, 4) for k, v in self.__dict__.items()}


class HeadingEstimate:
    """The robot's turn since the start (degrees, counter-clockwise), from the reports: each
    module's yaw from its sensor's attitude (the horizontal direction of its x axis, or of
    its y axis for a rolling ring, whose x turns through the vertical), relative to its
    start, averaged over the modules (weighted by how level that axis lies) and over the
    last gait cycle."""

    def __init__(self, obs: Observation, dt: float, period_s: float, rolls: bool):
        self.axis = 1 if rolls else 0
        self.start = self._yaws(obs)[0]
        self.last = np.zeros_like(self.start)
        self.window: deque = deque(maxlen=max(1, round(period_s / dt)))
        self.window.append(0.0)

    def _yaws(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        v = obs.attitude[:, :, self.axis]  # the axis in the level frame
        return np.arctan2(v[:, 1], v[:, 0]), np.hypot(v[:, 0], v[:, 1]) ** 2

    def update(self, obs: Observation) -> float:
        """Fold one report in; returns the cycle-averaged turn (degrees)."""
        yaw, weight = self._yaws(obs)
        # unwrapped per module: each step is the shortest way from the last
        self.last = self.last + (yaw - self.start - self.last + np.pi) % (2 * np.pi) - np.pi
        turn = float(np.sum(weight * self.last) / max(float(weight.sum()), 1e-9))
        self.window.append(math.degrees(turn))
        return self.average

    @property
    def average(self) -> float:
        return float(np.mean(self.window))


class Steering:
    """A gait steered to `heading_deg` (start frame) or to `goal` (x, y in m, start frame;
    it steers towards it by dead reckoning and is `done` there). `turn` fixes the command
    instead (calibration runs)."""

    def __init__(self, gait: Gait, mapping: dict[int, str], calibration: Calibration | None,
                 heading_deg: float = 0.0, goal: tuple[float, float] | None = None,
                 turn: float | None = None, dt: float = 0.02):
        if calibration is None and turn is None:
            raise ValueError("steering needs a calibration (or a fixed turn command)")
        self.gait, self.mapping, self.cal = gait, mapping, calibration
        self.heading_deg, self.goal, self.fixed, self.dt = heading_deg, goal, turn, dt
        self.bias = math.radians(TURN_BIAS_DEG[gait.rolls])
        self._open = GaitController(gait, mapping)
        self.position = np.zeros(2)
        self.estimate = self.u = self._integral = 0.0
        self.trace: list[tuple[float, float, float, float]] = []  # t, heading, x, y
        self._done = False

    def start(self, obs: Observation) -> None:
        self._open.start(obs)
        self._heading = HeadingEstimate(obs, self.dt, self.gait.period, self.gait.rolls)
        if self.gait.rolls:
            sense = np.ones(len(obs.modules))
        else:
            sense = np.where(obs.accel[:, 2] >= 0, 1.0, -1.0)  # belly-up turns the other way
        self._sense = sense

    @property
    def done(self) -> bool:
        return self._done

    def travel_deg(self) -> float:
        """The estimated direction of travel (start frame)."""
        offset = self.cal.travel_deg if self.cal is not None else 0.0
        return self.estimate + offset

    def act(self, obs: Observation) -> np.ndarray:
        self.estimate = self._heading.update(obs)
        ramp = min(1.0, obs.t / self.gait.ramp_s) if self.gait.ramp_s > 0 else 1.0
        if self.fixed is not None:
            self.u = self.fixed
        else:
            self.u = self._command(ramp)
        targets = self._open.act(obs)
        targets[:, 0] += ramp * self.u * self.bias * self._sense
        self.trace.append((obs.t, self.travel_deg(), *self.position))
        return targets

    def _command(self, ramp: float) -> float:
        cal, dt = self.cal, self.dt
        theta = self.travel_deg()
        speed = cal.speed_mps + (cal.turn_speed_mps - cal.speed_mps) * abs(self.u)
        self.position += ramp * speed * dt * np.array([math.cos(math.radians(theta)),
                                                       math.sin(math.radians(theta))])
        want = self.heading_deg
        if self.goal is not None:
            to = np.asarray(self.goal) - self.position
            if float(np.hypot(*to)) < GOAL_RADIUS_M:
                self._done = True
            want = math.degrees(math.atan2(to[1], to[0]))
        err = wrap_deg(want - theta)
        rate = err / HEADING_TAU_S + self._integral - cal.drift_dps
        u = rate / cal.turn_dps if abs(cal.turn_dps) > 1e-6 else 0.0
        if abs(u) < 1.0:  # no wind-up while the command saturates
            self._integral += err / (HEADING_TAU_S * INTEGRAL_TAU_S) * dt
        return float(np.clip(u, -1.0, 1.0))


def calibrate(run: Callable[[Steering], tuple[np.ndarray, np.ndarray, list]], gait: Gait,
              mapping: dict[int, str]) -> Calibration:
    """Measure a gait's Calibration on a test floor, as one measures a robot with a tape:
    `run(steering)` drives a fresh copy of the robot with the steering controller for
    CALIBRATION_S and returns (times, start-frame centre-of-mass path (k, 2), the
    controller's trace). Turn commands 0, +1 and -1; the turn rates come from the robot's
    own heading estimate, the speed and travel angle from the measured path."""
    skip = gait.ramp_s + gait.period

    def one(u: float):
        s = Steering(gait, mapping, None, turn=u)
        times, path, trace = run(s)
        tr = np.array(trace)
        keep = tr[:, 0] >= skip
        rate = float(np.polyfit(tr[keep, 0], tr[keep, 1], 1)[0]) if keep.sum() > 2 else 0.0
        sel = times >= skip
        t, p = times[sel], path[sel]
        dist = float(np.hypot(*(p[-1] - p[0]))) if len(p) > 1 else 0.0
        speed = dist / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else 0.0
        seg = np.diff(p, axis=0)
        heading_at = np.interp(t[1:], tr[:, 0], tr[:, 1])
        travel = np.degrees(np.arctan2(seg[:, 1], seg[:, 0])) - heading_at
        weight = np.hypot(seg[:, 0], seg[:, 1])
        offset = math.degrees(math.atan2(float(np.sum(weight * np.sin(np.radians(travel)))),
                                         float(np.sum(weight * np.cos(np.radians(travel))))))
        return rate, speed, offset

    r0, v0, off0 = one(0.0)
    rp, vp, _ = one(1.0)
    rm, vm, _ = one(-1.0)
    return Calibration(v0, (vp + vm) / 2, off0, (rp - rm) / 2, r0)


def with_heading(gait: Gait, deg: float) -> Gait:
    """The gait with its declared heading turned by `deg` (the measurement's direction)."""
    return replace(gait, heading_deg=gait.heading_deg + deg)
