"""Gait tuning by CMA-ES (the `cma` package), scored over seeded perturbed starts.

A candidate gait is run from K starts, each joint moved by up to pipeline.START_JITTER_DEG
by its own seed, and scores the mean of the runs' scores less SPREAD_WEIGHT times their
standard deviation: a gait that only works from one exact pose loses. A run's score is, by
the objective, its centre-of-mass distance along the gait heading ("heading", the default:
straying more than HEADING_MARGIN_DEG from the heading costs score too) or its horizontal
displacement in any direction ("displacement", what the atlas counts), less penalties for
tipping and for tilting past TILT_MARGIN_DEG; a run that is not physical (docs/physics.md, "Physical
validity") scores as failed, so no search can find a gait that exploits the solver.

What is tuned: for a catalog entry, every wave parameter of its gait (period, and per role
and joint amplitude, offset, phase); for a shape the catalog does not know, the two
dozen numbers of `synthesis.SynthParams`. CMA-ES works on these scaled to [0, 1]. The runs of a
generation go out through `conro_mj.runs.engine` (Ray), one task per (candidate, start).
"""

from __future__ import annotations

import copy
import json
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from conro_mj.control import catalog as cat
from conro_mj.errors import InputError
from conro_mj.robot import module as mod
from conro_mj.runs import gait_quality

__all__ = [
    "CARRY_WEIGHT", "DIVERGED_SCORE", "HEADING_MARGIN_DEG", "OBJECTIVES", "PERIOD_BOUNDS_S",
    "SETTLE_S", "SIGMA0", "SPREAD_WEIGHT", "TILT_MARGIN_DEG", "TIP_PENALTY_M", "Found",
    "Target", "Trial", "TuneResult", "check_objective", "rekeyed", "robust_score", "run_score",
    "run_trial", "search", "start_seeds", "target_for", "tune", "wave_vector",
    "waves_from_vector",
]

TILT_MARGIN_DEG = 45.0  # tilting past this costs score (tipping is at gait.TIPPED_DEG)
HEADING_MARGIN_DEG = 10.0  # straying further than this from the heading costs score
SPREAD_WEIGHT = 1.0  # score = mean - SPREAD_WEIGHT * std over the seeded starts
TIP_PENALTY_M = 1.0  # score lost by a run that tips over
DIVERGED_SCORE = -10.0  # the score of a run whose physics diverged
# initial CMA-ES step, a fraction of each parameter's range: small when refining a catalog
# gait's many waves, larger over the synthesis parameters' two dozen numbers
SIGMA0 = {"catalog": 0.05, "synthesized": 0.15}
SETTLE_S = 1.0
PERIOD_BOUNDS_S = (0.3, 2.0)
OBJECTIVES = ("heading", "displacement")  # what a run's score measures (module docstring)
# a legged gait's score is divided by 1 + CARRY_WEIGHT * its shortfall (gait_quality): a
# quarter short of one target halves it, and the search still sees which is less short
CARRY_WEIGHT = 4.0


# --- what a candidate is ---------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """A shape to tune: its plan (JSON form), the module -> role mapping the gait is driven
    through (from identification or synthesis, never the plan), and a starting gait.

    `kind` "catalog" tunes `gait`'s waves directly; "synthesized" tunes SynthParams and
    remakes the gait from the discovered `configuration`."""

    name: str
    kind: str
    assembly: dict
    mapping: dict[int, str]
    gait: dict  # gait JSON (catalog form)
    configuration: object = field(default=None, repr=False)  # synthesized only

    def space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(start vector, lower bounds, upper bounds) of the tuned parameters."""
        if self.kind == "synthesized":
            from conro_mj.control import synthesis

            lo, hi = synthesis.SynthParams.bounds()
            start = synthesis.SynthParams().to_vector()
            return np.asarray(start, float), np.asarray(lo, float), np.asarray(hi, float)
        x, _, lo, hi = wave_vector(self.gait)
        return x, lo, hi

    def gait_json(self, x: np.ndarray) -> dict:
        """The candidate's gait (JSON form) for parameter vector x."""
        if self.kind == "synthesized":
            from conro_mj.control import synthesis

            made = synthesis.synthesize(self.configuration,
                                        synthesis.SynthParams.from_vector(x))
            return cat.gait_to_json(made.gait)
        _, slots, _, _ = wave_vector(self.gait)
        return waves_from_vector(self.gait, x, slots)


def target_for(assembly, catalog, name: str, synthesize: bool = False,
               start: str = "catalog") -> Target:
    """The tuning target of a robot, found the way the main command finds its gait: IR
    links, discovery, identification, then the catalog entry's gait, or a synthesized one
    (always, with `synthesize`). `start="synthesized"` starts a catalog entry's search from
    the synthesized gait, its waves carried over to the entry's roles module by module."""
    from conro_mj.runs import pipeline
    from conro_mj.topology import identification as ident

    if start not in ("catalog", "synthesized"):
        raise InputError(f"the start gait must be 'catalog' or 'synthesized', got {start!r}")
    pipeline.require_host(assembly)
    sensed = pipeline.sense(assembly)
    found = pipeline.discover_links(sensed)
    who = ident.identify(found, catalog, down=sensed.down)
    gait, mapping, source = pipeline.choose_gait(
        found, who, "synthesized" if synthesize else "auto")
    if source == "catalog" and start == "synthesized":
        made, made_map, _ = pipeline.choose_gait(found, who, "synthesized")
        gait = rekeyed(made, made_map, mapping)
    return Target(who.match or name, source, assembly.to_json(), mapping,
                  cat.gait_to_json(gait), found.configuration() if source == "synthesized"
                  else None)


def rekeyed(gait, old: dict[int, str], new: dict[int, str]):
    """The gait with each module's waves moved from its role in `old` to its role in `new`
    (both map the same physical modules)."""
    import dataclasses

    roles = {new[m]: gait.roles.get(role, {}) for m, role in old.items()}
    heading = next(m for m, role in old.items() if role == gait.heading_role)
    return dataclasses.replace(gait, roles=roles, heading_role=new[heading])


def wave_vector(gait_json: dict) -> tuple[np.ndarray, list, np.ndarray, np.ndarray]:
    """A gait's JSON flattened into (vector, slots, lower bounds, upper bounds): the period,
    then per role (sorted) and joint amplitude, offset and phase."""
    x, slots = [gait_json["period_s"]], [("period_s",)]
    lo, hi = [PERIOD_BOUNDS_S[0]], [PERIOD_BOUNDS_S[1]]
    for role in sorted(gait_json["roles"]):
        for joint in mod.JOINTS:
            wave = gait_json["roles"][role].get(joint, {})
            r = mod.JOINT_RANGE_DEG[joint][1]
            for key, (a, b) in (("amplitude_deg", (-r, r)), ("offset_deg", (-r, r)),
                                ("phase", (0.0, 1.0))):
                x.append(wave.get(key, 0.0) % 1.0 if key == "phase" else wave.get(key, 0.0))
                slots.append((role, joint, key))
                lo.append(a)
                hi.append(b)
    return np.array(x, float), slots, np.array(lo, float), np.array(hi, float)


def waves_from_vector(template: dict, x: np.ndarray, slots: list) -> dict:
    """The gait JSON with the vector's values in its slots, each wave kept in joint range."""
    g = copy.deepcopy(template)
    g["period_s"] = round(float(x[0]), 4)
    for value, slot in zip(x[1:], slots[1:], strict=True):
        role, joint, key = slot
        g["roles"].setdefault(role, {}).setdefault(joint, {})[key] = round(float(value), 3)
    for joints in g["roles"].values():
        for joint, w in joints.items():
            r = mod.JOINT_RANGE_DEG[joint][1]
            a, o = abs(w.get("amplitude_deg", 0.0)), w.get("offset_deg", 0.0)
            if a + abs(o) > r:
                w["amplitude_deg"] = round(math.copysign(max(0.0, r - abs(o)),
                                                        w.get("amplitude_deg", 0.0)), 3)
            w["phase"] = round(w.get("phase", 0.0) % 1.0, 4)
    return g


# --- one run, in a worker ----------------------------------------------------------------------


@dataclass(frozen=True)
class Trial:
    """One run of a candidate: the plan, the mapping, the gait JSON, from one seeded start."""

    assembly: dict
    mapping: dict[int, str]
    gait: dict
    seconds: float
    seed: list[int] | None
    settle_s: float = SETTLE_S
    friction: float | None = None  # the floor's (None: module.FLOOR_FRICTION)
    legs: dict[int, str] | None = None  # measure how the legs carry the body (gait_quality)
    spine: list[int] | None = None


_MODELS: dict[str, object] = {}  # per worker process: plan JSON -> compiled Robot


def run_trial(trial: Trial) -> dict:
    """Build (once per worker and plan), perturb the start, settle, run the gait; metrics."""
    from conro_mj.control.gait import run_gait
    from conro_mj.physics.sim import PhysicsDiverged, Sim
    from conro_mj.robot.assembly import from_dict
    from conro_mj.robot.model import build_model
    from conro_mj.runs import pipeline

    key = json.dumps([trial.assembly, trial.friction], sort_keys=True)
    robot = _MODELS.get(key)
    if robot is None:
        robot = _MODELS[key] = build_model(from_dict(trial.assembly), friction=trial.friction)
    sim = Sim(robot)
    if trial.seed is not None:
        pipeline.perturb_start(sim, trial.seed)
    sim.settle(trial.settle_s, check_every=trial.settle_s)
    roles = set(trial.mapping.values())
    gait = cat.parse_gait(trial.gait, roles, "candidate gait")
    meter = gait_quality.QualityMeter(trial.legs, trial.spine) if trial.legs else None
    try:
        w = run_gait(sim, gait, trial.mapping, trial.seconds, on_control=meter)
    except PhysicsDiverged as e:
        return {"diverged": str(e)}
    quality = meter.figures(gait.period, gait.ramp_s) if meter is not None else {}
    if quality:
        quality["min_lift_mm"] = min(quality["min_lift_mm"].values())
    return {"distance_m": w.distance_m, "displacement_m": w.displacement_m,
            "heading_error_deg": w.heading_error_deg, "max_lateral_m": w.max_lateral_m,
            "max_tilt_deg": w.max_tilt_deg, "tipped": bool(w.tipped)
            } | w.validity.to_json() | quality


def check_objective(objective: str) -> str:
    """The objective, if it is one of OBJECTIVES."""
    if objective not in OBJECTIVES:
        raise InputError(f"the tuning objective must be one of {', '.join(OBJECTIVES)}, got "
                         f"{objective!r}")
    return objective


def run_score(r: dict, objective: str = "heading") -> float:
    """One run's score: distance along the heading, or displacement, less the penalties
    (module docstring)."""
    check_objective(objective)
    if "diverged" in r or not r["physical"]:  # a gait that exploits the solver fails
        return DIVERGED_SCORE
    s = r["distance_m"] if objective == "heading" else r["displacement_m"]
    if r["tipped"]:
        s -= TIP_PENALTY_M
    if r["max_tilt_deg"] > TILT_MARGIN_DEG:
        s -= r["displacement_m"] * (r["max_tilt_deg"] - TILT_MARGIN_DEG) / 15
    if objective == "heading":
        # a path that wanders off and comes back is not straight: the worst of the final
        # heading error and the sideways excursion seen from the start
        stray = math.degrees(math.atan2(r["max_lateral_m"], max(r["distance_m"], 0.05)))
        off = max(r["heading_error_deg"], stray)
        if off > HEADING_MARGIN_DEG:
            s -= r["displacement_m"] * (off - HEADING_MARGIN_DEG) / 30
    if "clearance" in r:  # a legged gait, measured: it must carry its body
        short = gait_quality.shortfall(r["clearance"], r["min_lift_mm"], r["height_range_mm"])
        s = s / (1.0 + CARRY_WEIGHT * short) if s > 0 else s
    return float(s)


def robust_score(runs: list[dict], objective: str = "heading") -> float:
    """Mean of the runs' scores less SPREAD_WEIGHT times their standard deviation."""
    scores = np.array([run_score(r, objective) for r in runs])
    return float(scores.mean() - SPREAD_WEIGHT * scores.std())


# --- the search --------------------------------------------------------------------------------


@dataclass
class TuneResult:
    """The best gait found, its score and runs, the start's score, and every generation's
    best score (evaluations counted in candidates, each over `seeds` starts), by `objective`."""

    gait: dict
    score: float
    runs: list[dict]
    start_score: float
    history: list[float]
    evaluations: int
    vector: np.ndarray = field(default=None, repr=False)  # the best parameters, unscaled
    objective: str = "heading"  # what the scores measure (OBJECTIVES)


def start_seeds(seed: int, k: int) -> list[list[int]]:
    """The K perturbed starts every candidate is scored from (fixed for the whole search, so
    candidates are compared on equal terms)."""
    return [[seed, 1000 + i] for i in range(k)]


@dataclass(frozen=True)
class Found:
    """The best of a search: its score and payload, the start's score, best-so-far by
    generation, and how many candidates were scored."""

    score: float
    payload: Any
    start_score: float
    history: list[float]
    evaluations: int


def search(scored: Callable[[list[np.ndarray]], list[tuple[float, Any]]], u0: np.ndarray,
           sigma0: float, evals: int, seed: int = 0, popsize: int | None = None) -> Found:
    """CMA-ES maximising a score over the unit cube [0, 1]^d, from u0, for at most `evals`
    candidates (u0 included). `scored(us)` gives (score, payload) per candidate, in order;
    the search only sees scores, so it is tested on objectives whose optimum is known."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cma warns that matplotlib is missing
        import cma
    u0 = np.clip(np.asarray(u0, dtype=float), 0.0, 1.0)
    (best_score, best_payload), = scored([u0])
    start_score, history, used = best_score, [best_score], 1
    opts = {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9}
    if popsize:
        opts["popsize"] = int(popsize)
    es = cma.CMAEvolutionStrategy(u0.tolist(), sigma0, opts)
    while used < evals:
        us = es.ask()[: evals - used]  # the last generation may be cut by the budget
        results = scored([np.asarray(u, dtype=float) for u in us])
        if len(us) == es.popsize:
            es.tell(us, [-score for score, _ in results])
        used += len(us)
        for score, payload in results:
            if score > best_score:
                best_score, best_payload = score, payload
        history.append(best_score)
    return Found(best_score, best_payload, start_score, history, used)


def tune(target: Target, evals: int = 100, seconds: float = 10.0, seeds: int = 3,
         seed: int = 0, workers: int | None = None, address: str | None = None,
         popsize: int | None = None, sigma0: float | None = None, progress: bool = False,
         friction: float | list[float] | None = None,
         objective: str = "heading", carry: bool = False) -> TuneResult:
    """CMA-ES over the target's parameters for at most `evals` candidates (the start
    included), each scored over `seeds` perturbed starts of `seconds` of gait, on a floor of
    `friction` (None: module.FLOOR_FRICTION; a list: every start on every one of them, so a
    gait that only works on one floor loses too), by `objective` (OBJECTIVES). `carry`: a
    legged robot's score also shrinks by how far its gait falls short of carrying its body
    (gait_quality.shortfall). A run that is not physical scores as failed (DIVERGED_SCORE).

    Same target, arguments and seed: same result, whatever `workers` or `address`."""
    from conro_mj.runs import engine

    if evals < 1 or seeds < 1 or not (math.isfinite(seconds) and seconds > 0):
        raise InputError(f"tune needs evals >= 1, seeds >= 1 and seconds > 0, got {evals}, "
                         f"{seeds}, {seconds}")
    if sigma0 is not None and not (math.isfinite(sigma0) and 0 < sigma0 <= 1):
        raise InputError(f"the CMA-ES step must be in (0, 1], a fraction of each range, got "
                         f"{sigma0}")
    check_objective(objective)
    x0, lo, hi = target.space()
    span = np.where(hi > lo, hi - lo, 1.0)
    floors = friction if isinstance(friction, (list, tuple)) else [friction]
    starts = [(s, f) for f in floors for s in start_seeds(seed, seeds)]
    legs, spine = {}, None
    if carry:
        from conro_mj.robot.assembly import from_dict

        legs, spine = gait_quality.legs_and_spine(from_dict(target.assembly))

    def evaluate(xs: list[np.ndarray]) -> list[tuple[float, list[dict], dict, np.ndarray]]:
        xs = [np.clip(x, lo, hi) for x in xs]
        gaits = [target.gait_json(x) for x in xs]
        trials = [Trial(target.assembly, target.mapping, g, seconds, s, friction=f,
                        legs=legs or None, spine=spine) for g in gaits for s, f in starts]
        rows = engine.map_tasks(run_trial, trials, workers=workers, address=address,
                                progress=progress, desc=f"tuning {target.name}")
        rows = [r if isinstance(r, dict) else {"diverged": str(r)} for r in rows]
        out = []
        for i, g in enumerate(gaits):
            runs = rows[i * len(starts):(i + 1) * len(starts)]
            out.append((robust_score(runs, objective), runs, g, xs[i]))
        return out

    u0 = np.clip((x0 - lo) / span, 0.0, 1.0)

    def scored(us: list[np.ndarray]) -> list[tuple[float, tuple]]:
        xs = [x0 if np.array_equal(u, u0) else lo + u * span for u in us]  # the start exact
        return [(r[0], r[1:]) for r in evaluate(xs)]

    sigma0 = SIGMA0[target.kind] if sigma0 is None else sigma0
    found = search(scored, u0, sigma0, evals, seed, popsize)
    best_runs, best_gait, best_x = found.payload
    best_score, start_score, history, used = (found.score, found.start_score, found.history,
                                              found.evaluations)
    return TuneResult(best_gait, best_score, best_runs, start_score, history, used, best_x,
                      objective)
