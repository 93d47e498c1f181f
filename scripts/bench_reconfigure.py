"""Issue 11's targets as measured: the three shipped scenarios over seeds, and no switch on
stray links over every catalog gait.

- quadruped-drops-leg: detection latency (first report at the host - the undock) against two
  probe periods plus the re-discovery's link time; the 5-module robot's displacement and
  distance along its heading in the 20 s after the event, in robot lengths; and the dropped
  leg: how much further from the robot's centre of mass it is at the end of those 20 s
  (the target of the shape-change issue: at least 0.3 m), how far it was pushed along
  (target: not at all; from the switch, so it includes the leg's own fall once its latch
  opens, about 27 mm with the robot frozen) and for how long the robot touched it after the
  switch (simulated seconds with a contact between the two).
- undock variants (held out for the backing-away rule, chosen on the shipped scenario's
  leg; its angle was kept at 90 degrees after 120 was tried on them): every other undock
  of the quadruped and of the hexapod that splits the robot, at 8 s (the quadruped's
  shipped leg also at 6 and 10 s, a hexapod leg at 5 s), seed 0; then the same undocks and
  the shipped one each 1 s earlier, seed 1: the same part figures, and whether the robot
  backed away (its gait played backwards).
- snake-closes-loop: docked runs of SEEDS, simulated seconds from the request to the latch,
  what it was identified as, and the rolling distance of the ring after it.
- module-dies: detection latency of a power loss, the module reported missing, distance after.
- stray links: each catalog robot's gait for 20 s with the watch running and no event: the
  gait switches (must be 0) and the re-discoveries a change report started.
The latch event's cost is in scripts/bench_events.py, the watch's cost in scripts/bench.py.

    python scripts/bench_reconfigure.py [--seeds N] [--only NAME ...] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

from conro_mj.control import catalog as cat
from conro_mj.robot import module as mod
from conro_mj.runs import reconfigure, scenario

# (robot, undocking module, time s): every split of the two legged catalog robots but the
# shipped scenario's, which is where the backing-away rule was chosen
UNDOCK_VARIANTS = [("quadruped", 3, 8.0), ("quadruped", 1, 8.0), ("quadruped", 5, 8.0),
                   ("quadruped", 9, 6.0), ("quadruped", 9, 10.0), ("quadruped", 2, 8.0),
                   ("hexapod", 4, 8.0), ("hexapod", 5, 8.0), ("hexapod", 6, 8.0),
                   ("hexapod", 7, 8.0), ("hexapod", 7, 5.0), ("hexapod", 8, 8.0),
                   ("hexapod", 9, 8.0), ("hexapod", 2, 8.0), ("hexapod", 1, 8.0)]


def _after(run: reconfigure.Run, since: float, seconds: float):
    """Run on to `since + seconds` and return the COM displacement and distance along the
    heading of the gait then running, over that window."""
    import numpy as np

    while run.time < since - 1e-9:
        run.step()
    r = run.running
    if r is None:
        return None
    mods = list(r.mapping)
    com0 = run.sim.com(mods)
    part = sorted(run.gone)  # modules that left the host's robot (measured, not controlled)
    part0 = run.sim.com(part) if part else None
    carried = touched = 0.0
    end = since + seconds
    while run.time < end - 1e-9:
        before = run.time
        run.step()
        if part:
            carried = max(carried, float(np.linalg.norm((run.sim.com(part) - part0)[:2])))
            touched += (run.time - before) * _touching(run.sim, part, mods)
    if run.running is not r:
        return None
    com1 = run.sim.com(mods)
    moved = com1 - com0
    moved[2] = 0.0
    apart = None
    if part:
        apart = (float(np.linalg.norm((run.sim.com(part) - com1)[:2]))
                 - float(np.linalg.norm((part0 - com0)[:2])))
    return (float(np.linalg.norm(moved)), float(moved @ r.heading), r.segment.robot_length_m,
            apart, carried if part else None, touched if part else None)


def _left_behind(rows: list[dict]) -> tuple[int, int]:
    """Of the rows with a dropped part measured: how many left it behind (the shape-change
    issue's target: at least 0.3 m further, pushed under 0.02 m), and how many there are."""
    measured = [r for r in rows if r.get("part_apart_m") is not None]
    return sum(r["part_apart_m"] >= 0.3 and r["part_carried_m"] < 0.02
               for r in measured), len(measured)


def _touching(sim, part, robot) -> bool:
    """Whether a contact joins a module of `part` to one of `robot` now (measured, as the
    bench's figures are; no controller reads it)."""
    import numpy as np

    if sim.data.ncon == 0:
        return False
    owner = sim.robot.module_of_body()[sim.model.geom_bodyid[sim.data.contact.geom]]
    a, b = np.isin(owner, part), np.isin(owner, robot)
    return bool(np.any((a[:, 0] & b[:, 1]) | (a[:, 1] & b[:, 0])))


def _event_row(name: str, sc: scenario.Scenario, catalog, window: float) -> dict:
    run = reconfigure.Run(sc, catalog)
    e, out = sc.events[0], run.outcomes[0]
    while run.time < e.at + 30.0:  # until the host walks on with the new shape, or it failed
        run.step()
        if run.time > e.at and (out.reason is not None or (
                out.gait_source is not None and run.running is not None)):
            break
    start = run.time
    moved = _after(run, start, window) if window else None
    found = [f for f in run.rediscoveries if f.reason == "change"]
    link_time = found[0].finished_s - found[0].started_s if found else None
    row = {"scenario": name, "seed": sc.seed, "ok": out.ok, "done_s": out.done_s,
           "latency_s": None if out.detected_s is None else out.detected_s - out.done_s,
           "rediscovery_link_s": link_time, "identified": out.identified,
           "gait_source": out.gait_source, "gone": sorted(run.gone),
           "missing": sorted(run.missing), "reason": out.reason}
    if moved is not None:
        row.update(displacement_m=moved[0], distance_m=moved[1], robot_length_m=moved[2],
                   tipped=run.running.segment.tipped, part_apart_m=moved[3],
                   part_carried_m=moved[4], part_touched_s=moved[5],
                   reversed=run.running.segment.reversed)
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    names = ("quadruped-drops-leg", "variants", "module-dies", "snake-closes-loop", "stray")
    p.add_argument("--only", nargs="+", default=list(names), choices=names)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    catalog = cat.load_catalog()
    rows = []
    for name, window in (("quadruped-drops-leg", 20.0), ("module-dies", 10.0),
                         ("snake-closes-loop", 20.0)):
        if name not in args.only:
            continue
        base = scenario.load_scenario(name, catalog)
        for seed in range(args.seeds):
            sc = dataclasses.replace(base, seed=seed, seconds=1e9)
            rows.append(_event_row(name, sc, catalog, window))
    sets = [(0, UNDOCK_VARIANTS),
            (1, [(r, m, at - 1.0) for r, m, at in [*UNDOCK_VARIANTS, ("quadruped", 9, 8.0)]])]
    variants = [_event_row("variant", scenario.from_dict(
        {"robot": robot, "seconds": 3600, "seed": seed,
         "events": [{"at": at, "undock": {"module": m}}]}, catalog=catalog), catalog, 20.0)
        | {"robot": robot, "module": m, "at": at}
        for seed, cases in sets for robot, m, at in cases] if "variants" in args.only else []
    stray = {}
    for entry in sorted(e.name for e in catalog) if "stray" in args.only else ():
        sc = scenario.from_dict({"robot": entry, "seconds": 20.0}, catalog=catalog)
        out = reconfigure.run_scenario(sc, catalog)
        stray[entry] = {"gait_switches": len(out.segments) - 1, "rediscoveries": sum(
            r.reason == "change" for r in out.rediscoveries)}
    wall = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"runs": rows, "variants": variants, "stray_rediscoveries": stray,
                          "wall_s": wall}, indent=1))
        return 0
    bound = 2 * mod.WATCH_PERIOD
    for name in ("quadruped-drops-leg", "module-dies", "snake-closes-loop"):
        rs = [r for r in rows if r["scenario"] == name]
        if not rs:
            continue
        ok = [r for r in rs if r["ok"]]
        print(f"\n{name}: {len(ok)}/{len(rs)} events done")
        print(f"{'seed':>4} {'done s':>7} {'latency s':>9} {'<= 2P+link':>10} {'identified':>12} "
              f"{'disp m':>7} {'dist m':>7} {'lengths':>7} {'tipped':>6} {'part +m':>7} "
              f"{'pushed m':>8} {'touch s':>7}  reason")
        for r in rs:
            lat, link = r["latency_s"], r["rediscovery_link_s"]
            within = (lat is not None and link is not None and lat <= bound + link + 1e-9)
            disp = r.get("displacement_m")
            lengths = disp / r["robot_length_m"] if disp is not None else None
            print(f"{r['seed']:>4} {_f(r['done_s'], 2):>7} {_f(lat, 3):>9} {str(within):>10} "
                  f"{str(r['identified']):>12} {_f(disp, 3):>7} {_f(r.get('distance_m'), 3):>7}"
                  f" {_f(lengths, 1):>7} {str(r.get('tipped')):>6} "
                  f"{_f(r.get('part_apart_m'), 3):>7} {_f(r.get('part_carried_m'), 3):>8} "
                  f"{_f(r.get('part_touched_s'), 2):>7}  {r['reason'] or ''}")
        lat = [r["latency_s"] for r in ok if r["latency_s"] is not None]
        if lat:
            print(f"latency median {statistics.median(lat):.3f} s, max {max(lat):.3f} s "
                  f"(two probe periods: {bound:.2f} s)")
        left, measured = _left_behind(rs)
        if measured:
            print(f"the dropped part left behind (>= 0.3 m further, pushed < 0.02 m): "
                  f"{left} of {measured}")
    for seed in sorted({r["seed"] for r in variants}):
        rs = [r for r in variants if r["seed"] == seed]
        print(f"\nundock variants (held out), seed {seed}: the dropped part after 20 s")
        print(f"{'robot':>10} {'undock':>6} {'at s':>5} {'part +m':>7} {'pushed m':>8} "
              f"{'touch s':>7} {'backed':>6}  reason")
        for r in rs:
            print(f"{r['robot']:>10} {r['module']:>6} {r['at']:>5.1f} "
                  f"{_f(r.get('part_apart_m'), 3):>7} {_f(r.get('part_carried_m'), 3):>8} "
                  f"{_f(r.get('part_touched_s'), 2):>7} {str(r.get('reversed')):>6}  "
                  f"{r['reason'] or ''}")
        left, measured = _left_behind(rs)
        print(f"left behind (>= 0.3 m further, pushed < 0.02 m): {left} of {measured}"
              f" measured ({len(rs) - measured} without a walk after the switch)")
    if stray:
        print("\n20 s of each catalog gait with the watch and no event: gait switches, and "
              "re-discoveries a change report started")
    for entry, r in stray.items():
        print(f"{entry:>10}: {r['gait_switches']} switches, {r['rediscoveries']} re-discoveries")
    print(f"wall {wall:.0f} s")
    return 0


def _f(x, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


if __name__ == "__main__":
    raise SystemExit(main())
