"""Time of the tree enumeration and of its straight-joint geometry check, per size (not a
timed test).

"enumerate_s" builds every tree up to N modules and removes duplicates by canonical key;
"geometry_s" flags the trees whose modules overlap with joints straight (the incremental
check `conro-mj enumerate` and the atlas use); "per_tree_ms" is geometry_s over every tree
checked, of all sizes up to N; "total_s" the two, what `conro-mj enumerate` and the atlas
spend (its fit is conro_mj/topology/enumerate.py's estimate_seconds). Usage:
python scripts/bench_enumerate.py [--max-modules N] [--orientations] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

from conro_mj.topology import enumerate as en


def measure(n: int, orientations: bool = False) -> dict:
    """Enumerate and geometry-check every tree of up to n modules; counts and times."""
    t0 = time.perf_counter()
    enumeration = en.enumerate_configurations(n, orientations)
    t1 = time.perf_counter()
    flags = en.overlap_flags(enumeration)
    t2 = time.perf_counter()
    trees = len(enumeration.configurations[n])
    return {"modules": n, "configurations": trees, "buildable": flags[n].count(False),
            "enumerate_s": round(t1 - t0, 2), "geometry_s": round(t2 - t1, 2),
            "total_s": round(t2 - t0, 2),
            "per_tree_ms": round(1000 * (t2 - t1) / sum(
                len(level) for level in enumeration.configurations.values()), 3)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--max-modules", type=int, default=7)
    p.add_argument("--orientations", action="store_true",
                   help="belly-up and belly-down docks told apart")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    rows = [measure(n, args.orientations) for n in range(3, args.max_modules + 1)]
    if args.json:
        print(json.dumps(rows))
        return
    cols = list(rows[0])
    print(" ".join(f"{c:>14}" for c in cols))
    for r in rows:
        print(" ".join(f"{r[c]:>14}" for c in cols))


if __name__ == "__main__":
    main()
