"""Every target of "any shape moves", measured: a table per target, ratios from one run.

    python scripts/bench_any_shape.py                   # everything (about half an hour on 2 cores)
    python scripts/bench_any_shape.py --only zero long  # some sections
    python scripts/bench_any_shape.py --quick           # smaller samples, for a look

Sections:
  zero        zero-shot synthesized gait, 20 s, on every straight-buildable 5-, 6- and
              7-module tree (--sample-7 K: a seeded sample of K seven-module trees)
  heldout     zero-shot on a seeded sample of 20 trees of each of 5-8 modules (80 in all)
  (--hold: zero and heldout with each tree held to its start heading, no bench: atlas --hold)
  tuned       CMA-ES (at most 100 candidates of 10 s, scored by displacement as the atlas
              counts) on a seeded sample of 40 six-module trees
  catalog     synthesized gait on the catalog shapes vs the catalog gait (zero-shot, and tuned
              from it with 300 candidates of 20 s)
  long        synthesized gait on snake30, snake60, snake100 for 20 s
  robust      every catalog gait from 10 seeded perturbed starts, and at friction 0.3 and 1.0
  throughput  atlas simulations per second on all cores vs cores x bare single-core MuJoCo
              replaying the same runs

All runs go through the whole pipeline (IR links, discovery, identification) on Ray.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import time

import mujoco

from conro_mj.control import catalog as cat
from conro_mj.robot import shapes
from conro_mj.runs import atlas, engine, pipeline, tune
from conro_mj.topology.enumerate import from_configuration
from conro_mj.topology.identification import Catalog

SECONDS = 20.0


def zero_shot(sizes, limit, workers, sample=None, hold=False):
    """Every tree of each size (or the first `limit`); the sizes in `sample` as a seeded
    sample of that many; `hold`: each held to its start heading with no bench."""
    print("\n## Zero-shot, 20 s (moved = displacement >= own length, upright, physical)"
          + (", heading held (no bench)" if hold else ""))
    print(f"{'modules':>8} {'shapes':>7} {'moved':>6} {'fraction':>9} {'tipped':>7} "
          f"{'unphys':>7} {'failed':>7} {'wall_s':>7}  target")
    for n, target in sizes:
        k = (sample or {}).get(n)
        rows, info = atlas.atlas(n, SECONDS, workers=workers, limit=None if k else limit,
                                 sample=k, progress=True, hold=hold)
        unphysical = sum(1 for r in rows if r["physical"] is False)
        print(f"{n:>8} {info['shapes']:>7} {info['moved']:>6} {info['fraction']:>9.3f} "
              f"{info['tipped']:>7} {unphysical:>7} {info['failed']:>7} {info['wall_s']:>7.1f}"
              f"  >= {target}" + (f"  (seeded sample of {k})" if k else ""))


def held_out_sample(per_size, sizes=(5, 6, 7, 8), seed=1, hold=False):
    """A seeded random sample of trees over several sizes, zero-shot, as one figure."""
    print(f"\n## Held out: a seeded sample of {per_size} trees of each of {sizes} modules"
          + (", heading held (no bench)" if hold else ""))
    moved = shapes_n = tipped = 0
    for n in sizes:
        rows, info = atlas.atlas(n, SECONDS, sample=per_size, sample_seed=seed, progress=True,
                                 hold=hold)
        moved, shapes_n, tipped = (moved + info["moved"], shapes_n + info["shapes"],
                                   tipped + info["tipped"])
        print(f"{n:>8} modules: {info['moved']}/{info['shapes']} moved, {info['tipped']} "
              f"tipped, {sum(1 for r in rows if r['physical'] is False)} unphysical, "
              f"{info['wall_s']:.0f} s")
    print(f"all: {moved}/{shapes_n} moved ({moved / shapes_n:.3f}), {tipped} tipped")


def tuned_sample(k, evals, workers):
    print(f"\n## Tuned: CMA-ES, at most {evals} candidates of {atlas.TUNE_SECONDS:g} s each "
          f"scored by {atlas.TUNE_OBJECTIVE}, on a seeded sample of {k} six-module trees, "
          f"then 20 s")
    configs = atlas.shapes_of(6)
    sample = sorted(random.Random(0).sample(range(len(configs)), k))
    from conro_mj.topology.identification import canonical_key

    tasks = [atlas.ShapeTask(i, canonical_key(configs[i]),
                             from_configuration(configs[i]).to_json(), SECONDS, 1.0,
                             evals, 0) for i in sample]
    t0 = time.perf_counter()
    rows = engine.map_tasks(atlas.run_shape, tasks, workers=workers, progress=True,
                            desc="tuned sample")
    ok = [r for r in rows if isinstance(r, dict)]
    for r in ok:
        if not r["moved"]:
            print(f"  not moved: six-module tree {r['index']} (atlas order), length "
                  f"{r['robot_length_m']:.3f} m, displacement {r['displacement_m']:.3f} m, "
                  f"along the heading {r['distance_m']:.3f} m, tipped {r['tipped']}")
    moved = sum(r["moved"] for r in ok)
    print(f"shapes {len(rows)}, moved {moved} ({moved / len(rows):.3f}; target >= 0.9), "
          f"failed {len(rows) - len(ok)}, wall {time.perf_counter() - t0:.0f} s")


def catalog_shapes(evals, workers, names=None):
    """Zero-shot and tuned synthesized gait against the catalog gait. Tuned: CMA-ES from the
    synthesized gait, 2 perturbed starts of the full 20 s per candidate. A shape with limbs
    is tuned over its waves (period, per role and joint amplitude, offset, phase), as
    `conro-mj tune NAME --start synthesized` does: its shared parameters bind every limb to
    one step. A ring or chain is tuned over the synthesis parameters, as `conro-mj learn`
    does: every link shares one template there, and free waves break it (measured on loop6:
    300 candidates over its waves ended tipped from the nominal start, over its parameters
    at 10.56 m)."""
    from conro_mj.control import synthesis

    print("\n## Catalog shapes: synthesized gait vs catalog gait, 20 s distance along heading")
    print(f"tuned: CMA-ES from the synthesized gait, {evals} candidates x 2 perturbed starts of "
          f"{SECONDS:g} s, then the nominal start; over the waves (shapes with limbs) or the "
          f"synthesis parameters (rings, chains)")
    catalog = cat.load_catalog()
    print(f"{'robot':>10} {'catalog_m':>10} {'zero_m':>8} {'zero/cat':>9} {'tuned_m':>8} "
          f"{'tuned/cat':>10} {'tipped':>7}  targets: zero >= 0.4, tuned >= 1.0")
    for e in sorted(catalog, key=lambda e: e.name):
        if names and e.name not in names:
            continue
        a = e.data.assembly
        ref = pipeline.walk(a, SECONDS, catalog).walk.distance_m
        zero = pipeline.walk(a, SECONDS, catalog, gait_source="synthesized").walk.distance_m
        tuned_m, tipped, space = float("nan"), "-", ""
        if evals:
            # (the entry's own configuration has the discovered one's structure: one sensing)
            limbed = bool(synthesis.analyse(e.configuration).limbs)
            target = (tune.target_for(a, catalog, e.name, start="synthesized") if limbed
                      else tune.target_for(a, catalog, e.name, synthesize=True))
            space = "params" if target.kind == "synthesized" else "waves"
            best = tune.tune(target, evals=evals, seconds=SECONDS, seeds=2, workers=workers,
                             progress=True)
            run = tune.run_trial(tune.Trial(target.assembly, target.mapping, best.gait,
                                            SECONDS, None))
            tuned_m, tipped = run.get("distance_m", float("nan")), run.get("tipped", True)
        print(f"{e.name:>10} {ref:>10.3f} {zero:>8.3f} {zero / ref:>9.2f} {tuned_m:>8.3f} "
              f"{tuned_m / ref:>10.2f} {tipped!s:>7}  {space}")


def long_chains(sizes):
    print("\n## Long chains, synthesized gait, 20 s (target: >= 1 m, not tipped)")
    print(f"{'robot':>9} {'distance_m':>11} {'displacement_m':>15} {'tipped':>7} "
          f"{'max_tilt':>9} {'wall_s':>7}")
    for n in sizes:
        t0 = time.perf_counter()
        w = pipeline.walk(shapes.snake(n), SECONDS, Catalog(), gait_source="synthesized").walk
        print(f"{'snake' + str(n):>9} {w.distance_m:>11.3f} {w.displacement_m:>15.3f} "
              f"{w.tipped!s:>7} {w.max_tilt_deg:>9.1f} {time.perf_counter() - t0:>7.1f}")


def _walk_row(task):
    name, seed, friction = task
    catalog = cat.load_catalog()
    run = pipeline.walk(cat.find(catalog, name).assembly, SECONDS, catalog, seed=seed,
                        friction=friction)
    return run.walk.distance_m, run.walk.tipped


def robustness(workers, starts):
    print(f"\n## Catalog gaits: {starts} perturbed starts (0.5 deg a joint) and friction, 20 s")
    print(f"{'robot':>10} {'nominal_m':>10} {'median_m':>9} {'worst_m':>8} {'worst/med':>10} "
          f"{'tipped':>7} {'mu=0.3':>7} {'mu=1.0':>7}  targets: none tipped, worst/med >= 0.8, "
          "each friction >= 0.5 nominal")
    names = sorted(e.name for e in cat.load_catalog())
    tasks = [(n, s, None) for n in names for s in [None, *range(starts)]]
    tasks += [(n, None, f) for n in names for f in (0.3, 1.0)]
    out = dict(zip(tasks, engine.map_tasks(_walk_row, tasks, workers=workers, progress=True,
                                           desc="robustness"), strict=True))
    for n in names:
        nominal = out[(n, None, None)][0]
        seeded = [out[(n, s, None)] for s in range(starts)]
        d = [x for x, _ in seeded]
        med, worst = statistics.median(d), min(d)
        print(f"{n:>10} {nominal:>10.3f} {med:>9.3f} {worst:>8.3f} {worst / med:>10.2f} "
              f"{sum(t for _, t in seeded):>7} {out[(n, None, 0.3)][0] / nominal:>7.2f} "
              f"{out[(n, None, 1.0)][0] / nominal:>7.2f}")


def _bare_steps_per_s(task) -> float:
    """Bare MuJoCo on one core replaying one atlas run: the shape's walk (settling and the
    synthesized gait, as the atlas runs it) is run once untimed with every physics step's
    control recorded, then `mujoco.rollout` replays exactly those controls from the same
    start state on the same model, timed: steps/s of the same motion without Python."""
    import numpy as np
    from mujoco import rollout

    from conro_mj.robot.assembly import from_dict
    from conro_mj.topology.identification import Catalog

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    controls, start = [], {}
    real = mujoco.mj_step

    def recording(m, d, nstep=1):
        if not start:
            state = np.empty(mujoco.mj_stateSize(m, spec))
            mujoco.mj_getState(m, d, state, spec)
            start.update(model=m, state=state, warm=d.qacc_warmstart.copy())
        controls.extend([d.ctrl.copy()] * nstep)
        real(m, d, nstep)

    mujoco.mj_step = recording
    try:
        pipeline.walk(from_dict(task), SECONDS, Catalog(), settle_s=1.0,
                      gait_source="synthesized")
    finally:
        mujoco.mj_step = real
    m = start["model"]
    control = np.array(controls)[None]
    t0 = time.perf_counter()
    rollout.rollout([m], [mujoco.MjData(m)], start["state"][None], control,
                    nstep=control.shape[1], initial_warmstart=start["warm"][None],
                    skip_checks=True)
    return control.shape[1] / (time.perf_counter() - t0)


def throughput(workers, limit):
    print("\n## Throughput: atlas of 5-module trees on all cores vs the bare-MuJoCo limit")
    t0 = time.perf_counter()
    info = engine.start(workers)
    configs = atlas.shapes_of(5)[:limit]
    plans = [from_configuration(c).to_json() for c in configs]
    bare = engine.map_tasks(_bare_steps_per_s, plans, workers=1)  # one at a time: one core
    rows, summary = atlas.atlas(5, SECONDS, workers=workers, limit=limit, progress=True)
    wall = summary["wall_s"]
    steps = [r["steps"] for r in rows]
    cores = info.cpus if workers is None else min(workers, info.cpus)
    limit_sims_s = cores / statistics.mean(s / b for s, b in zip(steps, bare, strict=True))
    got = len(rows) / wall
    print(f"Ray start-up {info.startup_s:.1f} s (not counted); {len(rows)} shapes in "
          f"{wall:.1f} s on {cores} cores: {got:.3f} sims/s; bare limit {limit_sims_s:.3f} "
          f"sims/s; ratio {got / limit_sims_s:.3f} (target >= 0.9); "
          f"bare timing {time.perf_counter() - t0 - wall:.1f} s")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="*", default=None,
                   choices=["zero", "heldout", "tuned", "catalog", "long", "robust",
                            "throughput"])
    p.add_argument("--catalog-evals", type=int, default=None, metavar="N",
                   help="catalog section: CMA-ES candidates per robot (0: zero-shot only)")
    p.add_argument("--sample-7", type=int, default=None, metavar="K",
                   help="zero section: a seeded sample of K seven-module trees, not all 6296")
    p.add_argument("--hold", action="store_true",
                   help="zero and heldout sections: each tree held to its start heading with "
                   "no bench (atlas --hold)")
    p.add_argument("--quick", action="store_true", help="small samples")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--robots", nargs="*", default=None,
                   help="catalog section: only these catalog entries")
    args = p.parse_args(argv)
    only = set(args.only or ["zero", "heldout", "tuned", "catalog", "long", "robust",
                             "throughput"])
    q = args.quick
    t0 = time.perf_counter()
    print(f"bench_any_shape: {os.cpu_count()} cores, quick={q}")
    if "zero" in only:
        zero_shot([(5, "0.6 (the choice set)"), (6, 0.6), (7, 0.6)], 40 if q else None,
                  args.workers, {7: args.sample_7} if args.sample_7 else None, args.hold)
    if "heldout" in only:
        held_out_sample(5 if q else 20, hold=args.hold)
    if "long" in only:
        long_chains((30,) if q else (30, 60, 100))
    if "robust" in only:
        robustness(args.workers, 3 if q else 10)
    if "catalog" in only:
        evals = args.catalog_evals if args.catalog_evals is not None else 12 if q else 300
        catalog_shapes(evals, args.workers, args.robots)
    if "tuned" in only:
        tuned_sample(4 if q else 40, 12 if q else 100, args.workers)
    if "throughput" in only:
        throughput(args.workers, 12 if q else 60)
    print(f"\nwall {time.perf_counter() - t0:.0f} s")
    engine.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
