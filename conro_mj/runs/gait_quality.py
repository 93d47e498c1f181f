"""How well a legged gait carries its body: a measurement of a walk, for benchmarks and tests.

A roboticist's reading of a legged gait, from the simulation (this is measurement, never
control): the spine (the modules that are not legs) should stay clear of the floor, every
foot should lift in every step cycle, and the body should not bound. Legs are the leaves of
the robot's structure; a leg's foot is its segment away from its dock. Sampled every control
period; cycles are whole gait periods after the gait's ramp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from conro_mj.control import catalog as cat
from conro_mj.physics.validity import Validity
from conro_mj.robot import module as mod
from conro_mj.robot.assembly import Assembly
from conro_mj.runs import pipeline

__all__ = ["MAX_HEIGHT_RANGE_MM", "MIN_CLEARANCE", "MIN_LIFT_MM", "GaitQuality", "QualityMeter",
           "legs_and_spine", "measure", "shortfall"]

# What a legged gait that carries its body reaches (issue 22's targets, after the Conro
# quadruped and hexapod of the role-based control papers, which walk on legs that carry the
# body): the spine clear of the floor in at least 90% of the samples, every foot lifting at
# least 10 mm in every cycle, the body's height varying by at most 15 mm within a cycle.
MIN_CLEARANCE = 0.9
MIN_LIFT_MM = 10.0
MAX_HEIGHT_RANGE_MM = 15.0


@dataclass(frozen=True)
class GaitQuality:
    """A walk's figures: distance and speed (in robot lengths per second); for a legged
    robot the fraction of samples with no spine module touching the floor, each leg's
    smallest lift over a cycle (mm), and the largest range of the body's height within a
    cycle (mm); and the validity report."""

    distance_m: float
    lengths_per_s: float
    tipped: bool
    validity: Validity
    legs: dict[int, str] = field(default_factory=dict)  # leg module -> its foot's segment
    clearance: float | None = None  # fraction of samples, None without legs
    min_lift_mm: dict[int, float] = field(default_factory=dict)  # per leg module
    height_range_mm: float | None = None
    cycles: int = 0

    def to_json(self) -> dict:
        def r(x, digits=3):
            return None if x is None else round(x, digits)
        return {"distance_m": r(self.distance_m), "lengths_per_s": r(self.lengths_per_s),
                "tipped": self.tipped, "clearance": r(self.clearance),
                "min_lift_mm": {str(m): r(v, 1) for m, v in sorted(self.min_lift_mm.items())},
                "height_range_mm": r(self.height_range_mm, 1), "cycles": self.cycles
                } | self.validity.to_json()


def legs_and_spine(assembly: Assembly) -> tuple[dict[int, str], list[int]]:
    """Leg module -> its foot segment, and the spine modules (those that are not legs).

    A leg is a module docked to exactly one other; a robot whose every module is a leg or
    has at most two neighbours (a chain, a ring) has no legs here: it does not walk on legs."""
    config = assembly.configuration()
    ports: dict[int, list[int]] = {m: [] for m in config.modules}
    for c in config.connections:
        ports[c.a].append(c.port_a)
        ports[c.b].append(c.port_b)
    if all(len(p) <= 2 for p in ports.values()):
        return {}, sorted(ports)
    legs = {m: "passive" if p == [mod.ACTIVE_PORT] else "active"
            for m, p in ports.items() if len(p) == 1}
    return legs, sorted(m for m in ports if m not in legs)


def shortfall(clearance: float, min_lift_mm: float, height_range_mm: float) -> float:
    """How far a legged gait falls short of the three targets, each as a fraction of its
    target, summed: 0 when it meets all three."""
    return (max(0.0, MIN_CLEARANCE - clearance) / MIN_CLEARANCE
            + max(0.0, MIN_LIFT_MM - min_lift_mm) / MIN_LIFT_MM
            + max(0.0, height_range_mm - MAX_HEIGHT_RANGE_MM) / MAX_HEIGHT_RANGE_MM)


class QualityMeter:
    """Samples a walk for GaitQuality: call it every control period (run_gait's
    `on_control(sim, t, targets)`), then `figures(gait.period, gait.ramp_s)`."""

    def __init__(self, legs: dict[int, str], spine: list[int]):
        self.legs, self.spine = legs, spine
        self.samples: list[tuple[float, bool, float, list[float]]] = []
        self._floor: tuple[int, np.ndarray] | None = None

    def __call__(self, sim, t: float, targets=None) -> None:
        m, d = sim.model, sim.data
        if self._floor is None:
            owner = sim.robot.module_of_body()[m.geom_bodyid]
            self._floor = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor"),
                           np.isin(owner, self.spine))
        floor, spine_geom = self._floor
        touching = any(floor in c.geom and spine_geom[c.geom[1] if c.geom[0] == floor
                                                       else c.geom[0]]
                       for c in (d.contact[:d.ncon] if d.ncon else []))
        height = float(np.mean([d.xipos[sim.robot.modules[s].body["body"]][2]
                                for s in self.spine]))
        feet = [_lowest(sim, leg, seg) for leg, seg in self.legs.items()]
        self.samples.append((t, touching, height, feet))

    def figures(self, period: float, ramp_s: float) -> dict:
        """clearance (over every sample), min_lift_mm (per leg) and height_range_mm over
        whole cycles after the ramp, and their number; a walk shorter than one cycle after
        the ramp lifted no foot (0 mm). An empty dict without legs or samples."""
        if not self.legs or not self.samples:
            return {}
        t = np.array([s[0] for s in self.samples])
        cycles = int(math.floor((t[-1] - ramp_s) / period)) if t[-1] > ramp_s else 0
        heights = np.array([s[2] for s in self.samples])
        feet = np.array([s[3] for s in self.samples])
        lifts = {leg: math.inf if cycles else 0.0 for leg in self.legs}
        height_range = 0.0
        for k in range(cycles):
            inside = (t >= ramp_s + k * period) & (t < ramp_s + (k + 1) * period)
            height_range = max(height_range, float(np.ptp(heights[inside])))
            for i, leg in enumerate(self.legs):
                lifts[leg] = min(lifts[leg], float(np.ptp(feet[inside, i])))
        return {"clearance": 1.0 - float(np.mean([s[1] for s in self.samples])),
                "min_lift_mm": {leg: 1000.0 * v for leg, v in lifts.items()},
                "height_range_mm": 1000.0 * height_range, "cycles": cycles}


def measure(assembly: Assembly, seconds: float, catalog=None, friction=None, seed=None
            ) -> GaitQuality:
    """Walk the robot (the whole pipeline, its catalog or synthesized gait) and measure it."""
    catalog = cat.load_catalog() if catalog is None else catalog
    legs, spine = legs_and_spine(assembly)
    meter = QualityMeter(legs, spine)
    run = pipeline.walk(assembly, seconds, catalog, seed=seed, friction=friction,
                        on_control=(lambda sim, t, targets, links: meter(sim, t))
                        if legs else None)
    w = run.walk
    length = run.robot_length_m
    return GaitQuality(w.distance_m, w.speed_mps / length if length else 0.0, w.tipped,
                       w.validity, dict(legs), **meter.figures(run.gait.period,
                                                               run.gait.ramp_s))


def _lowest(sim, module: int, segment: str) -> float:
    """The lowest z of a segment's bounding box (its foot, for a leg): Sim.box_corners lists
    a module's segments in module.SEGMENTS order."""
    return float(sim.box_corners([module])[mod.SEGMENTS.index(segment)][:, 2].min())
