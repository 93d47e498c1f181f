"""Measure the topology watch (conro_mj/sense/watch.py) on the paper's Fig. 9 quadruped.

For each change (a leg's IR link gone, a leg's latch opened with its face still touching,
a module killed) at loss 0 and 0.3 over a few seeds, with the change time spread over a
watch period: detection latency (change to the host's first report), the re-discovery's
link time (summed when a change takes two), time until the host knows (change to the last
re-discovery's end), messages per change (every report a module sent, also one that found
no way to the host or agreed with a result already made, plus the re-discoveries'
messages; the watch's probes are apart) and the number of re-discoveries. Then false
alarms: reports and re-discoveries in 20 s of nothing changing at 30% loss. Both full and
incremental re-discovery unless one is asked for. Runs in a few seconds.

    python scripts/bench_watch.py [--seeds N] [--mode full|incremental|both]
"""

from __future__ import annotations

import argparse
import statistics
import time

from conro_mj.physics.ir import HOST_ID, HOST_PORT, IRLinks
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.sense.watch import Watch

QUAD = shapes.quadruped()
IDS = [m.id for m in QUAD.modules]
LEG, SPINE_LEG = 9, 3  # leg 9 on 7.4; leg 3 on 7.2


def links(drop=(), extra=()) -> IRLinks:
    pairs = [((d.active, 1), (d.passive, d.port)) for d in QUAD.docks if d.active not in drop]
    pairs.append(((HOST_ID, HOST_PORT), (QUAD.host.module, QUAD.host.port)))
    peer = {}
    for a, b in [*pairs, *extra]:
        peer[a], peer[b] = b, a
    return IRLinks(peer)


def change(kind: str, loss: float, seed: int, at: float, incremental: bool) -> dict:
    w = Watch(links(), IDS, set(IDS), loss=loss, seed=seed, incremental=incremental)
    w.advance(at)
    reports0 = w.net.stats.reports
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
            # every report sent (also those that agreed, or found no way), the discoveries'
            "messages": w.net.stats.reports - reports0 + sum(d.result.messages for d in done),
            "rediscoveries": len(done),
            # the target: known within two periods plus the re-discovery's link time
            "on_target": done[-1].finished_s - at
            <= 2 * mod.WATCH_PERIOD + sum(d.result.link_time_s for d in done)}


def false_alarms(seed: int, stray: bool, seconds: float = 20.0) -> tuple[int, int]:
    """Reports and re-discoveries in `seconds` at 30% loss with no dock changing; `stray`:
    a passive-passive link (3.4 - 1.4) flickers, on and off every 0.1 s."""
    w = Watch(links(), IDS, set(IDS), loss=0.3, seed=seed)
    w.advance(5.0)  # after the start discovery
    reports0 = w.net.stats.reports
    on, off = links(extra=[((3, 4), (1, 4))]), links()
    done = []
    for k in range(round(seconds / 0.1)):
        if stray:
            w.set_links(on if k % 2 == 0 else off)
        done += [d for d in w.advance(5.0 + 0.1 * (k + 1)) if d.reason == "change"]
    return w.net.stats.reports - reports0, len(done)


def fmt(values: list[float], digits: int = 2) -> str:
    if not values:
        return "-"
    return (f"{statistics.mean(values):.{digits}f} "
            f"[{min(values):.{digits}f}, {max(values):.{digits}f}]")


def table(incremental: bool, seeds: int) -> None:
    print(f"\n{'incremental' if incremental else 'full'} re-discovery")
    head = (f"{'change':16} {'loss':>4} {'det':>4} {'latency s':>18} {'link time s':>18} "
            f"{'known after s':>18} {'messages':>18} {'redisc':>6} {'target':>6}")
    print(head)
    print("-" * len(head))
    for kind in ("leg link gone", "leg latch open", "module killed"):
        for loss in (0.0, 0.3):
            rows = [change(kind, loss, s, 5.0 + mod.WATCH_PERIOD * s / seeds, incremental)
                    for s in range(seeds)]
            ok = [r for r in rows if r["detected"]]
            print(f"{kind:16} {loss:4.1f} {len(ok):>2}/{len(rows):<1} "
                  f"{fmt([r['latency'] for r in ok]):>18} "
                  f"{fmt([r['link_time'] for r in ok]):>18} "
                  f"{fmt([r['known'] for r in ok]):>18} "
                  f"{fmt([r['messages'] for r in ok], 1):>18} "
                  f"{fmt([r['rediscoveries'] for r in ok], 1):>6} "
                  f"{sum(r['on_target'] for r in ok):>3}/{len(ok)}")


def alarm_line(seeds: int) -> None:
    expected = 11 * 20 / mod.WATCH_PERIOD * 0.51 ** (1 + mod.WATCH_RETRIES)
    print(f"\nfalse alarms in 20 s at loss 0.3, {seeds} seeds (expected from the arithmetic: "
          f"11 docked port ends x {20 / mod.WATCH_PERIOD:.0f} rounds x "
          f"0.51**{1 + mod.WATCH_RETRIES} = {expected:.3f} per 20 s)")
    for stray in (False, True):
        alarms = [false_alarms(s, stray) for s in range(seeds)]
        what = "a stray link flickering every 0.1 s" if stray else "nothing changing"
        print(f"  {what:36}: reports {sum(a for a, _ in alarms)}, "
              f"re-discoveries {sum(b for _, b in alarms)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--mode", choices=("full", "incremental", "both"), default="both",
                    help="full BUILDADJLIST, or re-ask only the reporting modules and what "
                         "lies beyond them")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"WATCH_PERIOD {mod.WATCH_PERIOD} s, WATCH_RETRIES {mod.WATCH_RETRIES}, "
          f"WATCH_TIMEOUT {mod.WATCH_TIMEOUT} s; {args.seeds} seeds, change at 5 s + "
          f"k/{args.seeds} period; mean [min, max]")
    print(f"target: known after <= 2 periods ({2 * mod.WATCH_PERIOD:.2f} s) + the "
          "re-discovery's link time (column target: runs that meet it)")
    modes = ("full", "incremental") if args.mode == "both" else (args.mode,)
    for mode in modes:
        table(mode == "incremental", args.seeds)
    alarm_line(args.seeds)
    print(f"wall time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
