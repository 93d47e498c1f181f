"""loop8 from each of its 8 rotations, 20 s of the catalog gait each: does it roll?

Rotation k turns the catalog ring by k modules in its plane (euler_deg about the ring's
axis), so module 1 + k rests where module 1 rests in the catalog pose while the host cable
stays on module 1: the pose the gait assumes no longer matches the anchor. `--host` instead
moves the cable to module 1 + k with the ring unturned (the anchor moves with the ring).
Prints per rotation: distance, heading error, tipped, who got link_1 and what decided.

    python scripts/bench_loop_rotations.py [--seconds 20] [--host] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from conro_mj.control import catalog as cat
from conro_mj.robot.assembly import Host
from conro_mj.runs import pipeline

DIAMETER_M = 0.296  # loop8's extent along its heading (robot_length_m)


def rotation(assembly, k: int, move_host: bool):
    """The catalog ring turned by k modules, or with the host cable moved by k modules."""
    if move_host:
        return dataclasses.replace(assembly, host=Host(1 + k, assembly.host.port))
    return dataclasses.replace(assembly, euler_deg=(0.0, 45.0 * k, 0.0))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--host", action="store_true", help="move the host cable instead")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    catalog = cat.load_catalog()
    spec = cat.find(catalog, "loop8")
    rows = []
    for k in range(8):
        run = pipeline.walk(rotation(spec.assembly, k, args.host), seconds=args.seconds,
                            catalog=catalog)
        who = run.identification
        rows.append({"rotation": k, "distance_m": round(run.walk.distance_m, 3),
                     "diameters": round(run.walk.distance_m / DIAMETER_M, 1),
                     "heading_error_deg": round(run.walk.heading_error_deg, 1),
                     "tipped": run.walk.tipped,
                     "link_1": next(m for m, r in who.mapping.items() if r == "link_1"),
                     "chosen_by": who.chosen_by, "root": run.sensed.robot.root})
    if args.json:
        print(json.dumps(rows))
        return 0
    cols = list(rows[0])
    print("  ".join(f"{c:>17}" for c in cols))
    for r in rows:
        print("  ".join(f"{str(r[c]):>17}" for c in cols))
    return 0


if __name__ == "__main__":
    sys.exit(main())
