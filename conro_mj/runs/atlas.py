"""The atlas: the synthesized gait on every straight-buildable tree of N modules, on Ray.

It is the honest measure of how general the controller is. Each shape from
`conro_mj.topology.enumerate` is built with the host cable on its first free port in canonical order
(`enumerate.from_configuration`), goes through the whole pipeline (IR links, discovery,
identification) and walks the gait synthesized from what discovery found, optionally tuned
first by CMA-ES for displacement, and optionally walked closed loop, held to its start
heading by the modules' inertial sensors (`hold`). A shape "moved" when its centre of mass
travelled at least its own length (gait.moved: the longer side of its footprint, along or
across its heading) without tipping, and physically (docs/physics.md, "Physical
validity"); its cost of transport is over that displacement, empty when it did not move its
length (the same figures as walk's).
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass
from pathlib import Path

from conro_mj.control.steering import PRIOR_RATE_DPS
from conro_mj.errors import InputError, check_number
from conro_mj.physics.validity import VALIDITY_KEYS

__all__ = [
    "COLUMNS", "ShapeTask", "TUNE_OBJECTIVE", "TUNE_SECONDS", "TUNE_SEEDS", "atlas",
    "pick", "run_shape", "shapes_of", "summary", "write_csv",
]

COLUMNS = ("index", "key", "modules", "robot_length_m", "displacement_m", "distance_m",
           "tipped", "moved", "cost_of_transport", *VALIDITY_KEYS, "tuned_evals", "held",
           "error")
TUNE_SECONDS = 10.0  # gait seconds per tuning run (the budget: 100 x 10 s)
TUNE_SEEDS = 1
# the atlas counts displacement in any direction, so its tuning scores that, without the
# heading objective's straightness penalties (see the tuned sample in docs/synthesis.md)
TUNE_OBJECTIVE = "displacement"


@dataclass(frozen=True)
class ShapeTask:
    """One atlas shape: its plan (JSON form) and how to run it."""

    index: int
    key: str
    assembly: dict
    seconds: float
    settle_s: float
    tune_evals: int = 0
    seed: int = 0
    params: tuple[tuple[str, float], ...] = ()  # SynthParams overrides (name, value)
    hold_dps: float | None = None  # held to its start heading on steering.side_prior(this)


def shapes_of(n: int) -> list:
    """Every straight-buildable tree of n modules (configurations, in enumeration order)."""
    from conro_mj.topology import enumerate as en

    if n < 1:
        raise InputError(f"an atlas needs at least 1 module per shape, got {n}")
    return en.buildable_configurations(en.enumerate_configurations(n), n)


def run_shape(task: ShapeTask) -> dict:
    """In a worker: (tune, then) walk the synthesized gait of one shape; its atlas row."""
    from conro_mj.control import synthesis
    from conro_mj.robot.assembly import from_dict
    from conro_mj.runs import pipeline, tune
    from conro_mj.topology.identification import Catalog

    assembly = from_dict(task.assembly)
    params, evals = synthesis.SynthParams(**dict(task.params)), 0
    if task.tune_evals > 0:
        target = tune.target_for(assembly, Catalog(), task.key, synthesize=True)
        best = tune.tune(target, evals=task.tune_evals, seconds=TUNE_SECONDS,
                         seeds=TUNE_SEEDS, seed=task.seed, workers=0, objective=TUNE_OBJECTIVE)
        params, evals = synthesis.SynthParams.from_vector(best.vector), best.evaluations
    closed = {}
    if task.hold_dps is not None:
        from conro_mj.control.steering import side_prior
        from conro_mj.runs.steer import Command

        closed = {"steer": Command(0.0, bench=False),
                  "calibration": side_prior(task.hold_dps)}
    run = pipeline.walk(assembly, task.seconds, Catalog(), settle_s=task.settle_s,
                        gait_source="synthesized", synth_params=params, **closed)
    w = run.walk
    return {"index": task.index, "key": task.key, "modules": len(assembly.modules),
            "robot_length_m": w.robot_length_m, "displacement_m": w.displacement_m,
            "distance_m": w.distance_m, "tipped": bool(w.tipped),
            "moved": bool(w.moved and not w.tipped and w.validity.physical),
            "cost_of_transport": w.cost_of_transport, **w.validity.to_json(),
            "tuned_evals": evals, "held": task.hold_dps is not None, "error": "",
            "steps": round(run.sensed.sim.time / run.sensed.sim.model.opt.timestep)}


def atlas(n: int, seconds: float = 20.0, tune_evals: int = 0, settle_s: float = 1.0,
          seed: int = 0, workers: int | None = None, address: str | None = None,
          progress: bool = False, limit: int | None = None, sample: int | None = None,
          sample_seed: int = 0, hold: bool = False) -> tuple[list[dict], dict]:
    """Rows (one per shape, in enumeration order) and the summary of an atlas of n modules.

    `limit` keeps only the first shapes (for quick looks and tests); `sample` a seeded
    random sample of that many (`sample_seed`; rows keep their enumeration index), for sizes
    too large to run whole. `hold` walks each gait closed loop, held to its start heading
    by the modules' inertial sensors on `steering.side_prior` (no bench calibration)."""
    from conro_mj.runs import engine
    from conro_mj.topology.enumerate import from_configuration
    from conro_mj.topology.identification import canonical_key

    seconds = check_number(seconds, "atlas seconds", low=0, strict=True)
    _check_pick(limit, sample)
    t0 = time.perf_counter()
    configs = shapes_of(n)
    picked = pick(len(configs), n, limit=limit, sample=sample, sample_seed=sample_seed)
    tasks = [ShapeTask(i, canonical_key(configs[i]), from_configuration(configs[i]).to_json(),
                       float(seconds), float(settle_s), int(tune_evals), int(seed),
                       hold_dps=PRIOR_RATE_DPS if hold else None)
             for i in picked]
    results = engine.map_tasks(run_shape, tasks, workers=workers, address=address,
                               progress=progress, desc=f"atlas of {n}")
    rows = []
    for t, r in zip(tasks, results, strict=True):
        if not isinstance(r, dict):
            r = dict.fromkeys(COLUMNS, "") | {"index": t.index, "key": t.key,
                                              "modules": n, "error": str(r)}
        rows.append(r)
    return rows, summary(n, rows, time.perf_counter() - t0) | {"held": bool(hold)}


def pick(count: int, n: int, limit: int | None = None, sample: int | None = None,
         sample_seed: int = 0) -> list[int]:
    """Indices of the trees an atlas of `count` trees of n modules runs: all, the first
    `limit`, or a seeded sample of `sample` of them (the draw every tool shares)."""
    _check_pick(limit, sample)
    if sample is None:
        return list(range(count)[:limit])
    if sample > count:
        raise InputError(f"an atlas sample of {sample} shapes from {count} trees of {n} modules")
    return sorted(random.Random(sample_seed).sample(range(count), sample))


def _check_pick(limit: int | None, sample: int | None) -> None:
    """Refuse a limit or sample that keeps no shapes, and the two together."""
    if limit is not None and limit < 1:
        raise InputError(f"an atlas limit keeps the first shapes: it must be at least 1, got "
                         f"{limit}")
    if sample is not None and (limit is not None or sample < 1):
        raise InputError(f"an atlas sample is a number of shapes of at least 1, without a "
                         f"limit; got sample {sample}, limit {limit}")


def summary(n: int, rows: list[dict], wall_s: float) -> dict:
    """The atlas in one object: shapes, how many moved (and the fraction), how many tipped."""
    moved = sum(1 for r in rows if r["moved"] is True)
    return {"modules": n, "shapes": len(rows), "moved": moved,
            "fraction": round(moved / len(rows), 4) if rows else 0.0,
            "tipped": sum(1 for r in rows if r["tipped"] is True),
            "failed": sum(1 for r in rows if r["error"]),
            "wall_s": round(wall_s, 2)}


def write_csv(rows: list[dict], path: str | Path) -> Path:
    """The atlas rows as a CSV (the COLUMNS)."""
    from conro_mj.runs import sweep

    return sweep.write_csv(rows, path, COLUMNS)
