"""Closed-loop runs: discover, identify, calibrate the gait, then hold a heading or walk to
a goal with the steering controller (control/steering.py).

The calibration is a test-bench measurement, as a user would make it with a tape on the
floor: three short runs of an unperturbed copy of the robot (turn commands 0, +1, -1) on the
run's floor, whose paths are measured. The run itself is closed loop on the modules' reports
alone; its figures (the final error, the path) are measured afterwards, like every walk's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from conro_mj.control.gait import Gait, WalkResult, run_controller
from conro_mj.control.steering import Calibration, Steering, calibrate
from conro_mj.errors import InputError
from conro_mj.runs import pipeline
from conro_mj.sense.observe import Observer
from conro_mj.topology import identification as ident

__all__ = ["Steered", "sides", "start_frame", "steer"]


@dataclass
class Steered:
    """A closed-loop run: the walk as measured, the calibration it used, the command.

    goal_error_m: how far the centre of mass ended from the goal (None: heading hold);
    reached: the controller stopped at its dead-reckoned goal within the time;
    path_m: length of the centre of mass's path; trace: (t, estimated travel heading,
    estimated x, y) per control period, the controller's own view (start frame).
    """

    walked: pipeline.Walked
    calibration: Calibration
    heading_deg: float
    goal: tuple[float, float] | None
    goal_error_m: float | None
    reached: bool
    path_m: float
    final_heading_deg: float  # the direction of the whole displacement, start frame
    trace: np.ndarray = field(repr=False)
    path: np.ndarray = field(repr=False)  # the centre of mass's path, start frame (k, 2)

    @property
    def walk(self) -> WalkResult:
        return self.walked.walk

    def to_json(self) -> dict:
        w = self.walk
        out = self.walked.to_json() | {
            "command": ({"goal": list(self.goal)} if self.goal is not None
                        else {"heading_deg": self.heading_deg}),
            "calibration": self.calibration.to_json(),
            "final_heading_deg": round(self.final_heading_deg, 2),
            "path_length_m": round(self.path_m, 4),
            "time_s": round(w.seconds, 3),
        }
        if self.goal is not None:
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


def _drive(sensed: pipeline.Sensed, gait: Gait, mapping: dict[int, str], steering: Steering,
           seconds: float, measure_deg: float, seed) -> WalkResult:
    ref = next(m for m, r in mapping.items() if r == gait.heading_role)
    observer = Observer(sensed.sim, list(mapping), seed=seed)
    steering.dt = observer.period
    return run_controller(sensed.sim, steering, observer, mapping, seconds,
                          (ref, gait.heading_deg + measure_deg, gait.rolls))


def _heading_unit(w: WalkResult, measure_deg: float) -> np.ndarray:
    """The start frame's x axis from a run measured `measure_deg` off it."""
    a = -math.radians(measure_deg)
    h = w.heading[:2]
    return np.array([h[0] * math.cos(a) - h[1] * math.sin(a),
                     h[0] * math.sin(a) + h[1] * math.cos(a)])


def steer(assembly, seconds: float = 60.0, heading_deg: float = 0.0,
          goal: tuple[float, float] | None = None, catalog: ident.Catalog | None = None,
          seed=None, friction: float | None = None, gait_source: str = "auto",
          calibration: Calibration | None = None) -> Steered:
    """Discover and identify the robot, calibrate its gait (unless `calibration` is given)
    and run it closed loop for at most `seconds`: held to `heading_deg`, or walked to `goal`
    (x, y m in the start frame: x along the gait's heading, y to its left), where it stops.

    Raises:
        InputError: no host cable, a bad assembly, an unknown robot with
            gait_source="catalog" (walk=None is not steerable), a goal that is not finite.
    """
    if goal is not None:
        goal = tuple(float(x) for x in goal)
        if len(goal) != 2 or not all(math.isfinite(x) for x in goal):
            raise InputError(f"a goal is two finite numbers (x y in m), got {goal}")
    pipeline.require_host(assembly)
    from conro_mj.control import catalog as cat

    catalog = cat.load_catalog() if catalog is None else catalog
    sensed = pipeline.sense(assembly, pipeline.SETTLE_S, seed, friction)
    found = pipeline.discover_links(sensed)
    who = ident.identify(found, catalog, down=sensed.down)
    chosen = pipeline.choose_gait(found, who, gait_source)
    if chosen is None:
        return None
    gait, mapping, source = chosen
    lateral = sides(found, gait, mapping, sensed.down)
    if calibration is None:
        def bench(s: Steering):
            bench_robot = pipeline.sense(assembly, pipeline.SETTLE_S, None, friction)
            w = _drive(bench_robot, gait, mapping, s, calibration_seconds(gait), 0.0, 0)
            return w.times, start_frame(w, w.heading[:2]), s.trace

        calibration = calibrate(bench, gait, mapping, lateral)
    measure = heading_deg
    if goal is not None:
        measure = math.degrees(math.atan2(goal[1], goal[0]))
    steering = Steering(gait, mapping, calibration, heading_deg=heading_deg, goal=goal,
                        sides=lateral)
    w = _drive(sensed, gait, mapping, steering, seconds, measure,
               0 if seed is None else seed)
    x_axis = _heading_unit(w, measure)
    path = start_frame(w, x_axis)
    seg = np.diff(path, axis=0)
    end = path[-1]
    final = math.degrees(math.atan2(end[1], end[0])) if np.hypot(*end) > 1e-9 else 0.0
    err = None if goal is None else float(np.hypot(*(np.asarray(goal) - end)))
    walked = pipeline.Walked(found, who, w, w.robot_length_m, sensed, gait, mapping, source)
    return Steered(walked, calibration, heading_deg, goal, err, steering.done,
                   float(np.hypot(seg[:, 0], seg[:, 1]).sum()), final,
                   np.array(steering.trace), path)


def calibration_seconds(gait: Gait) -> float:
    from conro_mj.control.steering import CALIBRATION_S

    return max(CALIBRATION_S, gait.ramp_s + 4 * gait.period)
