"""Batch evaluation: robots x scaled gaits through the whole pipeline, on Ray, to a CSV.

Sweep spec (JSON):

    {"robots": ["snake6", "quadruped"],      catalog entries, builder names or assembly files
     "seconds": 5,                           gait seconds per run (after settling)
     "settle_s": 0.5,                        optional, default 0.5
     "seed": 0,                              optional, default 0 (the CLI's --seed overrides)
     "friction": 0.3,                        optional floor friction, a number or a list of
                                             numbers (each a run axis); default 0.3
     "grid": {"period_scale": [0.8, 1.0],    optional; each a list of factors, default [1.0]
              "amplitude_scale": [0.8, 1.0]}}

Each run goes the way of the main command: build, settle, IR links, discovery,
identification, then the identified entry's gait (or, for a shape the catalog does not
know, one synthesized from its structure) with its period multiplied by `period_scale` and
every joint wave's amplitude by `amplitude_scale` (clipped to the joint range). The seed
perturbs the start (each joint by up to pipeline.START_JITTER_DEG), derived per run from
(seed, run index), so the table depends only on the spec and the seed, never on the number
of workers, machines or their order. The runs go through `conro_mj.runs.engine` (Ray).

Rows: see COLUMNS; a failed run keeps its robot and grid values and says why in `error`.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from conro_mj.errors import InputError, check_number, check_object, read_json, show
from conro_mj.physics.validity import VALIDITY_KEYS

__all__ = [
    "COLUMNS", "GRID_KEYS", "SpecError", "SweepTask", "check_spec", "load_spec", "run_spec",
    "run_task", "scaled_gait", "sweep", "write_csv",
]

GRID_KEYS = ("period_scale", "amplitude_scale")
COLUMNS = ("robot", "friction", "identified", "gait_source", "period_scale", "amplitude_scale",
           "seed", "seconds", "distance_m", "displacement_m", "speed_mps", "cost_of_transport",
           "mean_power_w", "heading_error_deg", "tipped", *VALIDITY_KEYS, "error")


class SpecError(InputError):
    """A sweep spec that cannot be run; the message names the entry."""


def load_spec(path: str | Path) -> dict:
    """Read and check a sweep spec; returns it with defaults filled in."""
    return check_spec(read_json(Path(path), SpecError, f"sweep spec {path}"))


def _positive(value, what: str) -> float:
    return check_number(value, f"sweep {what}", SpecError, low=0, strict=True)


def _seconds(value) -> float:
    """The spec's gait seconds: positive, and no more than a walk takes (gait.MAX_SECONDS)."""
    from conro_mj.control.gait import MAX_SECONDS

    seconds = _positive(value, "'seconds'")
    if seconds > MAX_SECONDS:
        raise SpecError(f"sweep 'seconds' must be at most {MAX_SECONDS:g}, got {show(value)}")
    return seconds


def check_spec(spec: dict) -> dict:
    """The spec with defaults filled in; SpecError naming the first bad entry."""
    if not isinstance(spec, dict) or not isinstance(spec.get("robots"), list) or not spec["robots"]:
        raise SpecError("sweep spec needs a non-empty list 'robots'")
    for i, r in enumerate(spec["robots"]):
        if not isinstance(r, str) or not r:
            raise SpecError(f"sweep robots[{i}] must be a robot name or an assembly file, "
                            f"got {show(r)}")
    check_object(spec, "sweep spec", {"robots"},
                 {"seconds", "settle_s", "seed", "grid", "friction"}, SpecError)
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
            "seconds": _seconds(spec.get("seconds", 5.0)),
            "settle_s": _positive(spec.get("settle_s", 0.5), "'settle_s'"), "seed": seed,
            "grid": grid}


def _frictions(value) -> list[float]:
    """The spec's "friction": a number or a non-empty list of numbers, each positive and
    finite; missing: [module.FLOOR_FRICTION]."""
    from conro_mj.robot import module as mod
    from conro_mj.robot.model import check_friction

    if value is None:
        return [mod.FLOOR_FRICTION]
    values = value if isinstance(value, list) else [value]
    if not values:
        raise SpecError("sweep 'friction' must be a number or a non-empty list of numbers")
    try:
        return [check_friction(v) for v in values]
    except InputError as e:
        raise SpecError(f"sweep 'friction': {e}") from None


def scaled_gait(gait, period_scale: float, amplitude_scale: float):
    """The gait with its period and every amplitude scaled (amplitude clipped to range)."""
    from conro_mj.robot import module as mod

    roles = {}
    for role, waves in gait.roles.items():
        roles[role] = {}
        for j, w in waves.items():
            lo, hi = mod.joint_range(j)
            room = max(0.0, min(hi - w.offset, w.offset - lo))
            amp = float(np.clip(w.amplitude * amplitude_scale, -room, room))
            roles[role][j] = dataclasses.replace(w, amplitude=amp)
    return dataclasses.replace(gait, period=gait.period * period_scale, roles=roles)


@dataclass(frozen=True)
class SweepTask:
    """One run of a sweep, as plain data a worker can rebuild everything from."""

    index: int
    robot: str
    assembly: dict  # the assembly's JSON form
    friction: float | None
    period_scale: float
    amplitude_scale: float
    seconds: float
    settle_s: float
    seed: int | None
    catalog_dir: str


def run_task(task: SweepTask) -> dict:
    """One run in a worker: the whole pipeline (IR, discovery, identification, the catalog
    or synthesized gait, scaled), from a start perturbed by (seed, index)."""
    from conro_mj.control import catalog as cat
    from conro_mj.robot.assembly import from_dict
    from conro_mj.runs import pipeline

    scale = functools.partial(scaled_gait, period_scale=task.period_scale,
                              amplitude_scale=task.amplitude_scale)
    run = pipeline.walk(from_dict(task.assembly), task.seconds,
                        cat.load_catalog(task.catalog_dir), settle_s=task.settle_s,
                        seed=None if task.seed is None else [task.seed, task.index],
                        transform=scale, friction=task.friction)
    w = run.walk
    return {**_row_head(task), "identified": run.identification.match,
            "gait_source": run.gait_source, "seconds": round(w.seconds, 6),
            "distance_m": w.distance_m, "displacement_m": w.displacement_m,
            "speed_mps": w.speed_mps, "cost_of_transport": w.cost_of_transport,
            "mean_power_w": w.mean_power_w, "heading_error_deg": w.heading_error_deg,
            "tipped": bool(w.tipped), **w.validity.to_json(), "error": ""}


def _row_head(task: SweepTask) -> dict:
    return {"robot": task.robot, "friction": task.friction, "period_scale": task.period_scale,
            "amplitude_scale": task.amplitude_scale, "seed": task.seed}


def sweep(configs, gait_params_grid: dict, seconds: float, workers: int | None = None,
          seed: int | None = 0, settle_s: float = 0.5, catalog_dir=None,
          progress: bool = True, address: str | None = None, friction=None) -> list[dict]:
    """Run every robot in `configs` with every combination of the grid, on Ray.

    `gait_params_grid`: {"period_scale": [...], "amplitude_scale": [...]} (missing: [1.0]).
    `friction`: the floor friction, a number or a list (None: module.FLOOR_FRICTION).
    `workers`: runs at once (default: every CPU of the Ray instance); `address`: a Ray
    cluster to join (default: a local instance). Rows come back in grid order (robot,
    friction, period_scale, amplitude_scale) whatever the workers' timing; same seed, same rows. A
    run that fails becomes a row whose `error` says why."""
    from conro_mj.control import catalog as cat
    from conro_mj.runs import engine

    checked = check_spec({"robots": list(configs), "grid": gait_params_grid,
                          "friction": friction})
    grid = checked["grid"]
    catalog_dir = str(cat.CATALOG_DIR if catalog_dir is None else catalog_dir)
    catalog = cat.load_catalog(catalog_dir)
    assemblies = {name: cat.robot_assembly(name, catalog, "sweep robot").to_json()
                  for name in configs}  # fail before runs
    combos = itertools.product(configs, checked["friction"], grid["period_scale"],
                               grid["amplitude_scale"])
    tasks = [SweepTask(i, r, assemblies[r], f, float(p), float(a), float(seconds),
                       float(settle_s), seed, catalog_dir)
             for i, (r, f, p, a) in enumerate(combos)]
    rows = engine.map_tasks(run_task, tasks, workers=workers, address=address,
                            progress=progress, desc="sweep")
    return [row if isinstance(row, dict) else _failed_row(task, row)
            for task, row in zip(tasks, rows, strict=True)]


def _failed_row(task: SweepTask, error) -> dict:
    row = dict.fromkeys(COLUMNS, "")
    row.update(_row_head(task), error=str(error))
    return row


def write_csv(rows: list[dict], path: str | Path, columns: tuple[str, ...] = COLUMNS) -> Path:
    """Rows as a CSV with these columns, in this order (the folder is made if need be),
    whole or not at all: WriteError (one line) if the write fails."""
    import io

    from conro_mj.paths import write_files

    path = Path(path)
    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=columns)
    w.writeheader()
    for r in rows:
        w.writerow({k: r[k] for k in columns})
    write_files({path: text.getvalue()}, "the CSV")
    return path


def run_spec(path: str | Path, *, seed: int | None = None, workers: int | None = None,
             address: str | None = None) -> list[dict]:
    """The rows of the sweep a spec file describes (`conro-mj sweep`): `seed` None keeps the
    spec's; `workers` None uses every CPU of the Ray instance (see sweep)."""
    spec = load_spec(path)
    return sweep(spec["robots"], spec["grid"], spec["seconds"], workers=workers,
                 seed=spec["seed"] if seed is None else seed, settle_s=spec["settle_s"],
                 address=address, friction=spec["friction"])
