"""Canonical-key time beside networkx vf2pp, on the same pairs (not a timed test).

For each case (random trees and a ring of 10, 100, 1000 modules) the pair is a configuration and
a relabelled, reordered copy. "key" is the time to compute both canonical keys and compare them;
"vf2pp" the time of nx.vf2pp_is_isomorphic on the two vertex-labelled matching graphs (built
beforehand, not timed). Ratio = vf2pp / key. Usage: python scripts/bench_identify.py [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import networkx as nx

from conro_mj.topology.enumerate import random_tree, relabelled, ring
from conro_mj.topology.graphs import matching_graph
from conro_mj.topology.identification import canonical_key


def best_of(fn, repeats: int) -> float:
    """Smallest wall time of `repeats` calls, in seconds."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def bench_pair(name: str, a, b, repeats: int) -> dict:
    """Time key-and-compare against vf2pp for one pair; both must say 'isomorphic'."""
    ga, gb = matching_graph(a), matching_graph(b)
    same_key = canonical_key(a) == canonical_key(b)
    same_vf2pp = nx.vf2pp_is_isomorphic(ga, gb, node_label="label")
    if not (same_key and same_vf2pp):
        raise SystemExit(f"{name}: key says {same_key}, vf2pp says {same_vf2pp}")
    t_key = best_of(lambda: canonical_key(a) == canonical_key(b), repeats)
    t_vf2 = best_of(lambda: nx.vf2pp_is_isomorphic(ga, gb, node_label="label"), repeats)
    return {"case": name, "modules": len(a.modules), "key_s": t_key, "vf2pp_s": t_vf2,
            "ratio": t_vf2 / t_key}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON list instead of a table")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    rows = []
    for n in (10, 100, 1000):
        tree = random_tree(n, n)
        rows.append(bench_pair(f"random tree {n}", tree, relabelled(tree, 1), args.repeats))
        loop = ring(n)
        rows.append(bench_pair(f"ring {n}", loop, relabelled(loop, 2), args.repeats))
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        print()
        return 0
    print(f"{'case':<18}{'modules':>8}{'key (ms)':>12}{'vf2pp (ms)':>12}{'vf2pp/key':>11}")
    for r in rows:
        print(f"{r['case']:<18}{r['modules']:>8}{1e3 * r['key_s']:>12.3f}"
              f"{1e3 * r['vf2pp_s']:>12.3f}{r['ratio']:>11.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
