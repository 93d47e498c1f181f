"""Measure the topology watch (conro_mj/watch.py) on the paper's Fig. 9 quadruped.

For each change (a leg's IR link gone, a leg's latch opened with its face still touching,
a module killed) at loss 0 and 0.3 over a few seeds, with the change time spread over a
watch period: detection latency (change to the host's first report), the re-discovery's
link time (summed when a change takes two), time until the host knows (change to the last
re-discovery's end), messages per change (reports + re-discovery messages) and the number
of re-discoveries. Then false alarms: reports and re-discoveries in 20 s of nothing
changing at 30% loss. Runs in a few seconds.

    python scripts/bench_watch.py [--seeds N] [--incremental]
"""

from __future__ import annotations

import argparse
import statistics
import time

from conro_mj import module as M
from conro_mj import shapes
from conro_mj.ir import HOST_ID, HOST_PORT, IRLinks
from conro_mj.watch import Watch

QUAD = shapes.quadruped()
IDS = [m.id for m in QUAD.modules]
LEG, SPINE_LEG = 9, 3  # leg 9 on 7.4; leg 3 on 7.2


def links(drop=()) -> IRLinks:
    pairs = [((d.active, 1), (d.passive, d.port)) for d in QUAD.docks if d.active not in drop]
    pairs.append(((HOST_ID, HOST_PORT), (QUAD.host.module, QUAD.host.port)))
    peer = {}
    for a, b in pairs:
        peer[a], peer[b] = b, a
    return IRLinks(peer)


def change(kind: str, loss: float, seed: int, at: float, incremental: bool) -> dict:
    w = Watch(links(), IDS, set(IDS), loss=loss, seed=seed, incremental=incremental)
    w.advance(at)
    if kind == "leg link gone":
        w.set_links(links(drop={LEG}))
    elif kind == "leg latch open":
        w.set_latched(set(IDS) - {LEG})
    else:
        w.kill(SPINE_LEG, at=at)
    done = [d for d in w.advance(at + 10.0) if d.reason == "change"]
    if not done:
        return {"detected": False}
    return {"detected": True,
            "latency": done[0].reports[0].time_s - at,
            "link_time": sum(d.result.link_time_s for d in done),
            "known": done[-1].finished_s - at,
            "messages": sum(d.messages for d in done),
            "rediscoveries": len(done)}


def false_alarms(seed: int, seconds: float = 20.0) -> tuple[int, int]:
    w = Watch(links(), IDS, set(IDS), loss=0.3, seed=seed)
    w.advance(5.0)  # after the start discovery
    done = [d for d in w.advance(5.0 + seconds) if d.reason == "change"]
    return w.net.stats.reports, len(done)


def fmt(values: list[float], digits: int = 2) -> str:
    if not values:
        return "-"
    return (f"{statistics.mean(values):.{digits}f} "
            f"[{min(values):.{digits}f}, {max(values):.{digits}f}]")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--incremental", action="store_true",
                    help="re-ask only the reporting modules and what lies beyond them")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"WATCH_PERIOD {M.WATCH_PERIOD} s, WATCH_RETRIES {M.WATCH_RETRIES}, "
          f"WATCH_TIMEOUT {M.WATCH_TIMEOUT} s; {args.seeds} seeds, change at 5 s + "
          f"k/{args.seeds} period; {'incremental' if args.incremental else 'full'} "
          "re-discovery; mean [min, max]")
    print(f"target: latency <= 2 periods = {2 * M.WATCH_PERIOD:.2f} s\n")
    head = (f"{'change':16} {'loss':>4} {'det':>4} {'latency s':>18} {'link time s':>18} "
            f"{'known after s':>18} {'messages':>18} {'redisc':>6}")
    print(head)
    print("-" * len(head))
    for kind in ("leg link gone", "leg latch open", "module killed"):
        for loss in (0.0, 0.3):
            rows = [change(kind, loss, s, 5.0 + M.WATCH_PERIOD * s / args.seeds,
                           args.incremental) for s in range(args.seeds)]
            ok = [r for r in rows if r["detected"]]
            print(f"{kind:16} {loss:4.1f} {len(ok):>2}/{len(rows):<1} "
                  f"{fmt([r['latency'] for r in ok]):>18} "
                  f"{fmt([r['link_time'] for r in ok]):>18} "
                  f"{fmt([r['known'] for r in ok]):>18} "
                  f"{fmt([r['messages'] for r in ok], 1):>18} "
                  f"{fmt([r['rediscoveries'] for r in ok], 1):>6}")
    alarms = [false_alarms(s) for s in range(args.seeds)]
    print(f"\nfalse alarms, nothing changing, 20 s at loss 0.3 over {args.seeds} seeds: "
          f"reports {[a for a, _ in alarms]}, re-discoveries {[b for _, b in alarms]} "
          f"(expected per 20 s: 11 docked port ends x {20 / M.WATCH_PERIOD:.0f} rounds x "
          f"0.51**{1 + M.WATCH_RETRIES} = "
          f"{11 * 20 / M.WATCH_PERIOD * 0.51 ** (1 + M.WATCH_RETRIES):.3f})")
    print(f"wall time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
