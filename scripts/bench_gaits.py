"""Every catalog robot through the whole pipeline for 20 s of gait: a table of locomotion.

Build, settle, IR links, discovery, identification, then the identified gait through the
mapping. Prints distance, speed (m/s and robot lengths/s), heading error, tipping, mean
mechanical power and cost of transport; `--json` prints the rows as JSON.

    python scripts/bench_gaits.py [--seconds 20] [--friction 0.3] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from conro_mj.control import catalog as cat
from conro_mj.runs import pipeline


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--friction", type=float, default=None,
                   help="floor sliding friction (default: module.FLOOR_FRICTION)")
    p.add_argument("--json", action="store_true")
    p.add_argument("names", nargs="*", help="catalog entries (default: all)")
    args = p.parse_args(argv)
    catalog = cat.load_catalog()
    names = args.names or sorted(e.name for e in catalog)
    rows = []
    for name in names:
        spec = cat.find(catalog, name)
        t0 = time.perf_counter()
        run = pipeline.walk(spec.assembly, seconds=args.seconds, catalog=catalog,
                            friction=args.friction)
        wall = time.perf_counter() - t0
        w = run.walk
        length = run.robot_length_m
        rows.append({
            "robot": name, "identified": run.identification.match,
            "seconds": round(w.seconds, 2), "distance_m": round(w.distance_m, 3),
            "robot_length_m": round(length, 3), "lengths": round(w.distance_m / length, 2),
            "speed_mps": round(w.speed_mps, 4),
            "lengths_per_s": round(w.speed_mps / length, 3),
            "heading_error_deg": round(w.heading_error_deg, 1), "tipped": w.tipped,
            "max_tilt_deg": round(w.max_tilt_deg, 1),
            "mean_power_w": round(w.mean_power_w, 3),
            "cost_of_transport": (None if w.cost_of_transport is None
                                  else round(w.cost_of_transport, 2)),
            **w.validity.to_json(), "wall_s": round(wall, 1),
        })
    if args.json:
        print(json.dumps(rows))
        return 0
    cols = ["robot", "distance_m", "lengths", "speed_mps", "lengths_per_s",
            "heading_error_deg", "tipped", "max_tilt_deg", "mean_power_w", "cost_of_transport",
            "max_floor_penetration_mm", "max_module_penetration_mm", "max_joint_overshoot_deg",
            "max_weld_gap_mm", "physical", "wall_s"]
    from conro_mj.robot import module as mod

    friction = mod.FLOOR_FRICTION if args.friction is None else args.friction
    print(f"floor friction {friction}, {args.seconds:g} s of gait")
    print("  ".join(f"{c:>12}" for c in cols))
    for r in rows:
        print("  ".join(f"{str(r[c]):>12}" for c in cols))
    return 0


if __name__ == "__main__":
    sys.exit(main())
