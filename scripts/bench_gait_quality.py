"""How well every catalog gait carries its body, and whether its physics holds: a table.

Per catalog robot: distance and speed in robot lengths per second; for the legged ones the
fraction of time no spine module touches the floor, the smallest lift of any foot over a
step cycle and the largest range of the body's height within a cycle (targets of issue 22:
at least 90%, 10 mm and at most 15 mm); and the four validity figures with `physical`.
Run: python scripts/bench_gait_quality.py [--seconds S] [--friction F] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

from conro_mj.control import catalog as cat
from conro_mj.runs import gait_quality


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--friction", type=float, default=None)
    parser.add_argument("--only", nargs="*", default=None, help="catalog names (default all)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    catalog = cat.load_catalog()
    rows = []
    for entry in catalog:
        if args.only and entry.name not in args.only:
            continue
        t0 = time.perf_counter()
        spec = entry.data
        q = gait_quality.measure(spec.assembly, args.seconds, catalog, friction=args.friction)
        row = {"robot": entry.name} | q.to_json()
        row["min_lift_mm"] = round(min(q.min_lift_mm.values()), 1) if q.min_lift_mm else None
        row["wall_s"] = round(time.perf_counter() - t0, 1)
        rows.append(row)
    if args.json:
        print(json.dumps(rows))
        return 0
    cols = ["robot", "distance_m", "lengths_per_s", "tipped", "clearance", "min_lift_mm",
            "height_range_mm", "max_floor_penetration_mm", "max_module_penetration_mm",
            "max_joint_overshoot_deg", "max_weld_gap_mm", "max_weld_angle_deg", "physical",
            "wall_s"]
    print(f"{args.seconds:g} s walks, friction {args.friction or 'default'}")
    print("  ".join(f"{c:>12.12s}" for c in cols))
    for r in rows:
        print("  ".join(f"{'-' if r[c] is None else str(r[c]):>12.12s}" for c in cols))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
