"""Closed-loop runs: discover, identify, calibrate the gait, then hold a heading or walk to
a goal with the steering controller (control/steering.py).

The calibration is a test-bench measurement, as a user would make it with a tape on the
floor: nine 8 s runs of an unperturbed copy of the robot on the run's floor at fixed turn
commands, and two spins for a robot with sides (control/steering.calibrate), whose paths
are measured. The controller gets only
the numbers. The run itself is closed loop on the modules' reports alone; its figures (the
final error, the path) are measured afterwards, like every walk's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from conro_mj.control.gait import Gait, WalkResult
from conro_mj.control.steering import (
    CALIBRATION_S,
    GOAL_RADIUS_M,
    Calibration,
    Steering,
    calibrate,
    has_sides,
    side_prior,
    wrap_deg,
)
from conro_mj.errors import InputError
from conro_mj.runs import pipeline

__all__ = ["MAX_GOAL_M", "Command", "Steered", "bench_calibration", "run", "sides",
           "start_frame", "steer"]

MAX_GOAL_M = 1000.0  # input check, not physics: a goal further than this is refused


@dataclass(frozen=True)
class Command:
    """What a closed-loop walk is asked: hold `heading_deg` (start frame: 0 is the gait's
    heading at the start, counter-clockwise), or walk to `goal` (x, y m in the start frame:
    x along the gait's heading, y to its left, from the centre of mass) and stop there.
    `bench=False` holds the heading with no bench calibration (no simulator truth anywhere),
    on `steering.side_prior`."""

    heading_deg: float = 0.0
    goal: tuple[float, float] | None = None
    bench: bool = True  # False: held with no bench calibration (steering.side_prior; run)

    def __post_init__(self):
        try:
            heading = float(self.heading_deg)
        except (TypeError, ValueError):
            heading = math.nan
        if not (math.isfinite(heading) and abs(heading) <= 360.0):
            raise InputError(f"a heading is degrees in [-360, 360], got {self.heading_deg!r}")
        object.__setattr__(self, "heading_deg", heading)
        if not isinstance(self.bench, bool):
            raise InputError(f"bench is True or False, got {self.bench!r}")
        if self.goal is None:
            return
        try:
            goal = tuple(float(x) for x in self.goal)
        except (TypeError, ValueError):
            goal = ()
        if len(goal) != 2 or not all(math.isfinite(x) for x in goal):
            raise InputError(f"a goal is two finite numbers (x y in m), got {self.goal!r}")
        if heading != 0.0:
            raise InputError("a walk holds a heading or goes to a goal, not both")
        if not self.bench:
            raise InputError("a goal needs a bench calibration (the speed that dead-reckons "
                             "it); without one a walk can only hold a heading")
        away = math.hypot(*goal)
        if away > MAX_GOAL_M:
            raise InputError(f"the goal {goal} is more than {MAX_GOAL_M:g} m away (a Conro "
                             "robot walks about 0.1 m/s)")
        if away < GOAL_RADIUS_M:
            raise InputError(f"the goal {goal} is where the robot starts (within "
                             f"{GOAL_RADIUS_M} m): nothing to walk to")
        object.__setattr__(self, "goal", goal)

    @property
    def measure_deg(self) -> float:
        """The direction the run is measured along (start frame)."""
        if self.goal is not None:
            return math.degrees(math.atan2(self.goal[1], self.goal[0]))
        return self.heading_deg


@dataclass
class Steered:
    """What a closed-loop walk adds to a walk: the calibration it used, the command, and
    figures measured afterwards.

    goal_error_m: how far the centre of mass ended from the goal (None: heading hold);
    reached: the controller stopped at its dead-reckoned goal within the time;
    path_m: length of the centre of mass's path; final_heading_deg: the direction of the
    whole displacement (start frame); trace: (t, estimated travel heading, estimated x, y)
    per control period, the controller's own view; path: the centre of mass's path in the
    start frame (k, 2); spins: the turns in place made, (from s, to s or None, spin);
    sideless: held with no bench, but no module lies off the centre line, so the side swing
    it steers with does nothing (the gait ran as it is).
    """

    command: Command
    calibration: Calibration
    goal_error_m: float | None
    reached: bool
    path_m: float
    final_heading_deg: float
    trace: np.ndarray = field(repr=False)
    path: np.ndarray = field(repr=False)
    x_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0]), repr=False)
    spins: tuple[tuple[float, float | None, float], ...] = ()
    sideless: bool = False

    def to_world(self, points) -> np.ndarray:
        """Start-frame points (k, 2) as world (x, y) offsets from the start."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        left = np.array([-self.x_axis[1], self.x_axis[0]])
        return p[:, :1] * self.x_axis + p[:, 1:] * left

    @property
    def estimated_travel_deg(self) -> float:
        """The controller's own estimate of its direction of travel at the end (start frame,
        deg; from the reports: with no bench, its heading estimate)."""
        return float(self.trace[-1, 1]) if len(self.trace) else 0.0

    def summary_lines(self) -> list[str]:
        c, cal = self.command, self.calibration
        lo, hi = cal.turn_range_dps
        how = (f"turn rates {lo:.1f} to {hi:.1f} deg/s on the bench" if c.bench else
               "no bench: the side swing's assumed effect")
        lines = [f"closed loop: {how}; path {self.path_m:.2f} m, ended "
                 f"{self.final_heading_deg:.1f} deg (start frame)"]
        if self.sideless:
            lines.append("no module lies off the centre line: the side swing steers nothing, "
                         "the gait ran as it is, unsteered")
        if cal.limits == (0.0, 0.0):
            lines.append("no turn command kept the bench copy upright: the gait ran as it is, "
                         "unsteered")
        if c.goal is not None:
            how = "reached (dead reckoning)" if self.reached else "not reached in time"
            lines.append(f"goal ({c.goal[0]:g}, {c.goal[1]:g}) m: {how}; ended "
                         f"{self.goal_error_m:.3f} m from it")
        else:
            lines.append(f"heading {c.heading_deg:g} deg: ended "
                         f"{wrap_deg(self.final_heading_deg - c.heading_deg):+.1f} deg off it "
                         f"(its own estimate of its travel: {self.estimated_travel_deg:.1f} deg)")
        if self.spins:
            end = float(self.trace[-1, 0]) if len(self.trace) else 0.0
            spun = sum((end if b is None else b) - a for a, b, _ in self.spins)
            lines.append(f"turned in place {len(self.spins)} time(s), for {spun:.1f} s")
        return lines

    def to_json(self) -> dict:
        c = self.command
        out = {"command": ({"goal": list(c.goal)} if c.goal is not None
                           else {"heading_deg": c.heading_deg}),
               "bench": c.bench, "sideless": self.sideless,
               "calibration": self.calibration.to_json(),
               "final_heading_deg": round(self.final_heading_deg, 2),
               "estimated_travel_deg": round(self.estimated_travel_deg, 2),
               "path_length_m": round(self.path_m, 4),
               "turns_in_place": [{"from_s": round(a, 3),
                                   "to_s": None if b is None else round(b, 3), "spin": sp}
                                  for a, b, sp in self.spins]}
        if c.goal is not None:
            out |= {"goal_error_m": round(self.goal_error_m, 4), "reached": self.reached}
        return out


def start_frame(w: WalkResult, heading: np.ndarray) -> np.ndarray:
    """The centre of mass's path in the start frame (x along `heading`, y to its left)."""
    p = w.com_path[:, :2] - w.com_path[0, :2]
    left = np.array([-heading[1], heading[0]])
    return np.stack([p @ heading[:2], p @ left], axis=1)


def sides(found, gait: Gait, mapping: dict[int, str], down) -> dict[int, float]:
    """Each mapped module's offset to the left of the gait's heading line through the robot's
    middle, m, from the discovered structure (planar, joints straight) and the heading
    module's tilt report (a belly-up module's left is the other way)."""
    from conro_mj.control.synthesis import analyse

    if gait.rolls:
        return {}  # a ring's modules turn over: it has no fixed sides
    pose = analyse(found.configuration()).pose
    ref = next(m for m, r in mapping.items() if r == gait.heading_role)
    if ref not in pose:
        return {}
    flip = -1.0 if down.get(ref, (0.0, 0.0, -1.0))[2] > 0 else 1.0
    h = pose[ref][2] + flip * math.radians(gait.heading_deg)
    left = np.array([-math.sin(h), math.cos(h)])
    xy = {m: np.array(pose[m][:2]) for m in mapping if m in pose}
    if not xy:
        return {}
    middle = np.mean(list(xy.values()), axis=0)
    return {m: float((p - middle) @ left) * flip for m, p in xy.items()}


def _heading_unit(w: WalkResult, measure_deg: float) -> np.ndarray:
    """The start frame's x axis from a run measured `measure_deg` off it."""
    a = -math.radians(measure_deg)
    h = w.heading[:2]
    return np.array([h[0] * math.cos(a) - h[1] * math.sin(a),
                     h[0] * math.sin(a) + h[1] * math.cos(a)])


def bench_calibration(assembly, gait: Gait, mapping: dict[int, str], lateral,
                      friction: float | None = None, settle_s: float = pipeline.SETTLE_S,
                      source: str = "catalog", spins: bool = True) -> Calibration:
    """The gait's Calibration, measured on unperturbed copies of the robot on the floor
    (`source`: the gait's, which decides the controller steered, pipeline.base_controller;
    `spins=False` leaves the turns in place unmeasured, for a controller that will not
    make them)."""
    def bench(s: Steering):
        copy = pipeline.sense(assembly, settle_s, None, friction)
        w = pipeline.drive(copy, gait, mapping, s, calibration_seconds(gait))
        return w.times, start_frame(w, w.heading[:2]), s.trace, w.tipped

    return calibrate(bench, gait, mapping, lateral,
                     lambda: pipeline.base_controller(gait, mapping, source), spins)


def run(sensed: pipeline.Sensed, found, gait: Gait, mapping: dict[int, str], seconds: float,
        command: Command, assembly, *, calibration: Calibration | None = None,
        friction: float | None = None, settle_s: float = pipeline.SETTLE_S, seed=None,
        on_control=None, source: str = "catalog") -> tuple[WalkResult, Steered]:
    """The closed-loop walk of an identified robot (pipeline.walk with a `steer` command):
    calibrate (unless given; with `command.bench` False the given calibration or the side
    prior), then drive the steering controller for at most `seconds`."""
    lateral = sides(found, gait, mapping, sensed.down)
    if not command.bench:
        calibration = side_prior() if calibration is None else calibration
    elif calibration is None:
        calibration = bench_calibration(assembly, gait, mapping, lateral, friction, settle_s,
                                        source)
    steering = Steering(gait, mapping, calibration, heading_deg=command.heading_deg,
                        goal=command.goal, sides=lateral,
                        base=pipeline.base_controller(gait, mapping, source))
    w = pipeline.drive(sensed, gait, mapping, steering, seconds, command.measure_deg, seed,
                       on_control)
    x_axis = _heading_unit(w, command.measure_deg)
    path = start_frame(w, x_axis)
    seg = np.diff(path, axis=0)
    end = path[-1]
    final = math.degrees(math.atan2(end[1], end[0])) if np.hypot(*end) > 1e-9 else 0.0
    err = None if command.goal is None else float(np.hypot(*(np.asarray(command.goal) - end)))
    return w, Steered(command, calibration, err, steering.done,
                      float(np.hypot(seg[:, 0], seg[:, 1]).sum()), final,
                      np.array(steering.trace), path, x_axis,
                      tuple(tuple(x) for x in steering.spins),
                      not command.bench and not has_sides(lateral))


def steer(assembly, seconds: float = 60.0, heading_deg: float = 0.0,
          goal: tuple[float, float] | None = None, bench: bool = True,
          **walk_options) -> pipeline.Walked:
    """pipeline.walk closed loop: held to `heading_deg` or walked to `goal` (Command; `bench`
    False: held without a bench calibration); `walk_options` as pipeline.walk's (catalog,
    seed, friction, gait_source, ...)."""
    return pipeline.walk(assembly, seconds, steer=Command(heading_deg, goal, bench),
                         **walk_options)


def calibration_seconds(gait: Gait) -> float:
    """Seconds of each calibration run: CALIBRATION_S, or four cycles after the ramp."""
    return max(CALIBRATION_S, gait.ramp_s + 4 * gait.period)
