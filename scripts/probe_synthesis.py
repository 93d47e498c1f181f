"""Zero-shot probe of the synthesized gaits (issue 10, section 1), in one process.

Every straight-buildable tree of the given sizes is built (enumerate.from_configuration), settled
and discovered (pipeline.sense + discovery: synthesis sees only what discovery found), then
walked with the synthesized gait. "Moved" = centre-of-mass displacement of at least the robot's
own length (pipeline.robot_extent along the heading, or the larger horizontal box extent if
that is larger) without tipping. Also the catalog shapes against their catalog distance, and
the long chains.

    python scripts/probe_synthesis.py --sizes 4 5 --seconds 20 [--every 3] [--catalog] [--long]
    python scripts/probe_synthesis.py --set spine_lag=0.25 --set period_s=0.5 ...

Measured with the defaults of 2026-12-14 (20 s, one process): 4 modules 30/55 moved (55%);
5 modules 129/261 (49%); 6 modules, every 4th, 125/319 (39%). One-parameter changes then
tried on all 261 five-module trees, none better: legged_pitch_deg 20 (44%) / 38 (47%),
spine_yaw_deg 25 (46%), plant_deg 5 (49%). With today's defaults (2026-12-15: 25 deg lift,
the rear-limb step phase at 0.3, mirrored gaits) the atlas (its length is the footprint's
longer side) counts 159/261 five-module and 707/1274 six-module trees as moved; the
ref_phase scan is in synthesis.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time

import numpy as np

from conro_mj.control import catalog as cat
from conro_mj.control.gait import run_gait
from conro_mj.control.synthesis import SynthParams, mirror, synthesize
from conro_mj.robot import shapes
from conro_mj.runs.pipeline import discover_links, robot_extent, sense, walk
from conro_mj.topology import identification as ident
from conro_mj.topology.enumerate import enumerate_configurations, from_configuration


def buildable(n: int) -> list:
    """The straight-buildable trees of n modules (no overlap with joints straight)."""
    from conro_mj.robot.geometry import find_overlap

    return [c for c in enumerate_configurations(n).configurations[n] if find_overlap(c) is None]


def horizontal_extent(sim, modules) -> float:
    """Larger horizontal extent of the module boxes."""
    corners = sim.box_corners(list(modules))
    return float(max(np.ptp(corners[:, 0]), np.ptp(corners[:, 1])))


def walk_assembly(assembly, seconds: float, params: SynthParams):
    """Sense, discover, synthesize from the discovered configuration, walk; one row."""
    sensed = sense(assembly)
    found = discover_links(sensed).configuration()
    syn = synthesize(found, params)
    length = max(robot_extent(sensed.sim, syn.roles, syn.gait),
                 horizontal_extent(sensed.sim, syn.roles))
    r = run_gait(sensed.sim, syn.gait, syn.roles, seconds)
    return {"length": length, "disp": r.displacement_m, "dist": r.distance_m,
            "tipped": r.tipped, "moved": (r.displacement_m >= length) and not r.tipped,
            "limbs": len(syn.structure.limbs), "spine": len(syn.structure.spine)}


def probe_trees(n: int, seconds: float, every: int, params: SynthParams, verbose: bool):
    configs = buildable(n)[::every]
    keys = [ident.canonical_key(c) for c in configs]
    rows, t0 = [], time.perf_counter()
    for k, c in enumerate(configs):
        try:
            row = walk_assembly(from_configuration(c), seconds, params)
        except Exception as e:  # a failed run is a row, not the end of the probe
            row = {"error": repr(e), "moved": False, "disp": 0.0, "length": 1.0, "tipped": True,
                   "spine": 0, "limbs": 0}
        rows.append(row)
        if verbose:
            print(f"  {n}:{k:4d} spine {row['spine']} limbs {row['limbs']} "
                  f"disp {row['disp']:.3f} len {row['length']:.3f} tipped {row['tipped']} "
                  f"{'MOVED' if row['moved'] else ''} {row.get('error', '')}", flush=True)
    moved = sum(r["moved"] for r in rows)
    ratio = statistics.median(r["disp"] / r["length"] for r in rows)
    print(f"{n} modules: {moved}/{len(rows)} moved ({moved / len(rows):.0%}), "
          f"tipped {sum(r['tipped'] for r in rows)}, median {ratio:.2f} lengths, "
          f"{time.perf_counter() - t0:.0f} s", flush=True)
    print(f"  mirror pairs (both probed): {_mirror_pairs(keys, configs, rows)}", flush=True)
    return moved / len(rows)


def _mirror_pairs(keys, configs, rows) -> str:
    """How many mirror pairs moved both, one, or neither: a gait that is not mirrored with its
    shape shows as pairs where one moves and the other not (a few may differ anyway: the
    host cable's port is not mirrored, and float rounding is not mirror-symmetric)."""
    where = {k: i for i, k in enumerate(keys)}
    counts = {"both": 0, "one": 0, "neither": 0}
    for i, c in enumerate(configs):
        j = where.get(ident.canonical_key(mirror(c)))
        if j is None or j <= i:
            continue
        both = rows[i]["moved"] + rows[j]["moved"]
        counts[("neither", "one", "both")[both]] += 1
    return ", ".join(f"{k} {v}" for k, v in counts.items())


def probe_catalog(seconds: float, params: SynthParams):
    """Each catalog shape's synthesized gait against its catalog gait, both run here."""
    catalog = cat.load_catalog()
    for e in sorted(catalog, key=lambda e: e.name):
        a = e.data.assembly
        ref = walk(a, seconds, catalog).walk.distance_m
        r = walk(a, seconds, catalog, gait_source="synthesized", synth_params=params).walk
        print(f"{e.name:10s} dist {r.distance_m:6.3f} disp {r.displacement_m:6.3f} "
              f"catalog {ref:.3f} -> {r.distance_m / ref:5.0%} tipped {r.tipped}",
              flush=True)


def probe_long(seconds: float, params: SynthParams, sizes=(30, 60, 100)):
    for n in sizes:
        t0 = time.perf_counter()
        sensed = sense(shapes.snake(n))
        found = discover_links(sensed).configuration()
        syn = synthesize(found, params)
        r = run_gait(sensed.sim, syn.gait, syn.roles, seconds)
        print(f"snake{n}: dist {r.distance_m:.3f} disp {r.displacement_m:.3f} tipped {r.tipped} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", type=int, nargs="*", default=[])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--catalog", action="store_true")
    ap.add_argument("--long", action="store_true")
    ap.add_argument("--verbose", "-v", action="store_true")
    ap.add_argument("--set", action="append", default=[], help="NAME=VALUE parameter override")
    args = ap.parse_args(argv)
    over = {k: float(v) for k, v in (s.split("=") for s in args.set)}
    params = dataclasses.replace(SynthParams(), **over)
    print(params, flush=True)
    for n in args.sizes:
        probe_trees(n, args.seconds, args.every, params, args.verbose)
    if args.catalog:
        probe_catalog(args.seconds, params)
    if args.long:
        probe_long(args.seconds, params)
    return 0


if __name__ == "__main__":
    sys.exit(main())
