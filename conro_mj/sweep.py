"""Batch evaluation: catalog robots x scaled gaits, in parallel worker processes, to a CSV.

Sweep spec (JSON):

    {"robots": ["snake6", "quadruped"],      catalog entry names
     "seconds": 5,                           gait seconds per run (after settling)
     "settle_s": 0.5,                        optional, default 0.5
     "seed": 0,                              optional, default 0 (the CLI's --seed overrides)
     "friction": 0.3,                        optional floor friction, a number or a list of
                                             numbers (each a run axis); default 0.3
     "grid": {"period_scale": [0.8, 1.0],    optional; each a list of factors, default [1.0]
              "amplitude_scale": [0.8, 1.0]}}

Each run takes the catalog entry's gait and multiplies its period by `period_scale` and
every joint wave's amplitude by `amplitude_scale` (clipped to the joint range), then walks
the reference assembly with the catalog's module -> role mapping (no discovery: the sweep
measures gaits). The seed drives a small random perturbation of the start (each module's
initial joint angles +-`JITTER_DEG`), derived per run from (seed, run index), so the table
depends only on the spec and the seed, never on the number of workers or their order.

Rows: robot, friction, period_scale, amplitude_scale, seed, seconds, distance_m, speed_mps,
cost_of_transport, mean_power_w, heading_error_deg, tipped, max_interpenetration_m.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import multiprocessing as mp
import os
from pathlib import Path

import numpy as np

from conro_mj.errors import InputError, read_json, show

GRID_KEYS = ("period_scale", "amplitude_scale")
COLUMNS = ("robot", "friction", "period_scale", "amplitude_scale", "seed", "seconds", "distance_m",
           "speed_mps", "cost_of_transport", "mean_power_w", "heading_error_deg", "tipped",
           "max_interpenetration_m")
JITTER_DEG = 0.5  # start-pose perturbation per joint, degrees (0 with seed=None)


class SpecError(InputError):
    """A sweep spec that cannot be run; the message names the entry."""


def load_spec(path: str | Path) -> dict:
    """Read and check a sweep spec; returns it with defaults filled in."""
    return check_spec(read_json(Path(path), SpecError, f"sweep spec {path}"))


def _positive(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise SpecError(f"sweep {what} must be a positive finite number, got {show(value)}")
    return float(value)


def check_spec(spec: dict) -> dict:
    """The spec with defaults filled in; ValueError naming the first bad entry."""
    if not isinstance(spec, dict) or not isinstance(spec.get("robots"), list) or not spec["robots"]:
        raise SpecError("sweep spec needs a non-empty list 'robots'")
    unknown = set(spec) - {"robots", "seconds", "settle_s", "seed", "grid", "friction"}
    if unknown:
        raise SpecError(f"sweep spec has unknown key {sorted(unknown)[0]!r}")
    if not isinstance(spec.get("grid", {}), dict):
        raise SpecError("sweep 'grid' must be an object of lists")
    grid = dict(spec.get("grid", {}))
    bad = set(grid) - set(GRID_KEYS)
    if bad:
        raise SpecError(f"sweep grid key {sorted(bad)[0]!r} not in {GRID_KEYS}")
    for k in GRID_KEYS:
        values = grid.setdefault(k, [1.0])
        if not isinstance(values, list) or not values or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                and v > 0 for v in values):
            raise SpecError(f"sweep grid {k!r} must be a non-empty list of positive numbers")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"sweep 'seed' must be a non-negative integer, got {show(seed)}")
    return {"robots": list(spec["robots"]), "friction": _frictions(spec.get("friction")),
            "seconds": _positive(spec.get("seconds", 5.0),
                                                                 "'seconds'"),
            "settle_s": _positive(spec.get("settle_s", 0.5), "'settle_s'"), "seed": seed,
            "grid": grid}


def _frictions(value) -> list[float]:
    """The spec's "friction": a number or a non-empty list of numbers, each positive and
    finite; missing: [module.FLOOR_FRICTION]."""
    from conro_mj import module as mod
    from conro_mj.model import check_friction

    if value is None:
        return [mod.FLOOR_FRICTION]
    values = value if isinstance(value, list) else [value]
    if not values:
        raise SpecError("sweep 'friction' must be a number or a non-empty list of numbers")
    try:
        return [check_friction(v) for v in values]
    except ValueError as e:
        raise SpecError(f"sweep 'friction': {e}") from None


def scaled_gait(gait, period_scale: float, amplitude_scale: float):
    """The gait with its period and every amplitude scaled (amplitude clipped to range)."""
    from conro_mj import module as mod

    roles = {}
    for role, waves in gait.roles.items():
        roles[role] = {}
        for j, w in waves.items():
            lo, hi = mod.joint_range(j)
            room = max(0.0, min(hi - w.offset, w.offset - lo))
            amp = float(np.clip(w.amplitude * amplitude_scale, -room, room))
            roles[role][j] = dataclasses.replace(w, amplitude=amp)
    return dataclasses.replace(gait, period=gait.period * period_scale, roles=roles)


def _run(task: tuple) -> dict:
    """One run in a worker: (index, robot, friction, period_scale, amplitude_scale, seconds,
    settle_s, seed, catalog_dir)."""
    index, name, friction, p_scale, a_scale, seconds, settle_s, seed, catalog_dir = task
    from conro_mj import catalog as cat
    from conro_mj.gait import run_gait
    from conro_mj.model import build_model
    from conro_mj.sim import Sim

    spec = cat.find(cat.load_catalog(catalog_dir), name)
    robot = build_model(spec.assembly, friction=friction)
    sim = Sim(robot)
    if seed is not None:  # a start pose perturbed in joints, servo commands and targets
        rng = np.random.default_rng([seed, index])
        start = robot.assembly.joint_angles()
        sim.set_joint_angles({
            m: {j: start.get(m, (0.0, 0.0))[k] + math.radians(JITTER_DEG) * rng.uniform(-1, 1)
                for k, j in enumerate(("yaw", "pitch"))}
            for m in robot.modules})
    sim.settle(settle_s, check_every=settle_s)
    w = run_gait(sim, scaled_gait(spec.gait, p_scale, a_scale), spec.roles, seconds)
    return {"robot": name, "friction": friction, "period_scale": p_scale,
            "amplitude_scale": a_scale, "seed": seed,
            "seconds": round(w.seconds, 6), "distance_m": w.distance_m, "speed_mps": w.speed_mps,
            "cost_of_transport": w.cost_of_transport, "mean_power_w": w.mean_power_w,
            "heading_error_deg": w.heading_error_deg, "tipped": bool(w.tipped),
            "max_interpenetration_m": w.max_interpenetration_m}


def sweep(configs, gait_params_grid: dict, seconds: float, workers: int | None = None,
          seed: int | None = 0, settle_s: float = 0.5, catalog_dir=None,
          progress: bool = True, friction=None) -> list[dict]:
    """Evaluate every catalog robot in `configs` with every combination of the grid.

    `gait_params_grid`: {"period_scale": [...], "amplitude_scale": [...]} (missing: [1.0]).
    `friction`: the floor friction, a number or a list (None: module.FLOOR_FRICTION).
    `workers`: processes (default: all cores; 1 runs in this process). Rows come back in
    grid order (robot, friction, period_scale, amplitude_scale), whatever the workers' timing; same
    seed, same rows. Progress (tqdm) goes to stderr, when it is a terminal."""
    from conro_mj import catalog as cat

    checked = check_spec({"robots": list(configs), "grid": gait_params_grid,
                          "friction": friction})
    grid = checked["grid"]
    catalog_dir = str(cat.CATALOG_DIR if catalog_dir is None else catalog_dir)
    catalog = cat.load_catalog(catalog_dir)
    for name in configs:  # unknown names fail here, before any worker starts
        cat.find(catalog, name)
    combos = itertools.product(configs, checked["friction"], grid["period_scale"],
                               grid["amplitude_scale"])
    tasks = [(i, r, f, float(p), float(a), float(seconds), float(settle_s), seed, catalog_dir)
             for i, (r, f, p, a) in enumerate(combos)]
    workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
    bar = _progress(len(tasks), progress)
    rows: list[dict | None] = [None] * len(tasks)
    try:
        if workers == 1:
            for t in tasks:
                rows[t[0]] = _run(t)
                bar.update(1)
        else:
            ctx = mp.get_context("spawn")  # no inherited MuJoCo/threads state
            with ctx.Pool(min(workers, len(tasks))) as pool:
                for t, row in zip(tasks, pool.imap(_run, tasks), strict=True):
                    rows[t[0]] = row
                    bar.update(1)
    finally:
        bar.close()
    return rows  # type: ignore[return-value]


def _progress(total: int, enabled: bool):
    from conro_mj import progress

    return progress.bar(total, "sweep", enabled, unit="run")


def write_csv(rows: list[dict], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in COLUMNS})
    return path


def main_sweep(args) -> int:
    """`conro-mj sweep SPEC.json --out results.csv [--workers N] [--seed S] [--json]`:
    args has .spec, .out, .workers (None = all cores), .seed (None = the spec's), .json."""
    from conro_mj.paths import check_output

    check_output(args.out, "--out")
    spec = load_spec(args.spec)
    seed = spec["seed"] if getattr(args, "seed", None) is None else args.seed
    rows = sweep(spec["robots"], spec["grid"], spec["seconds"], workers=args.workers,
                 seed=seed, settle_s=spec["settle_s"], friction=spec["friction"])
    write_csv(rows, args.out)
    if getattr(args, "json", False):
        print(json.dumps(rows))
    else:
        print(f"{len(rows)} runs -> {args.out}")
    return 0
