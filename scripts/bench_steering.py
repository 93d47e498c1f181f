"""Closed-loop steering against the targets of issue 24, as measured.

    python scripts/bench_steering.py                      # every section (about 30 min)
    python scripts/bench_steering.py --only heading goals # some sections
    python scripts/bench_steering.py --quick              # fewer starts, for a look

Sections:
  heading   every catalog robot, 10 perturbed starts on floors of friction 0.3 and 1.0,
            60 s held to its gait's heading: the final direction of the whole displacement
            (target: within 5 degrees of the command)
  chains    straight chains of 12-60 modules, the same (target: within 10 degrees)
  turning   every catalog robot's bench calibration: the heading rates the turn command
            reaches each way, the two spins' rates and circles, and whether it turns in place
            (at least 5 deg/s, the centre of mass on a circle of at most a module's length);
            then a seeded sample of 8 trees each of 5, 6 and 7 modules, which turn in place
  goals     every catalog robot to a goal 2 m away in each of 8 directions, 120 s, friction
            0.3 (target: within 0.15 m)
  rings     rings of 4-12 modules rolled by RingRoller (control/rolling.py), 5 perturbed
            starts, 20 s, friction 0.3 (target: at least 3 diameters forwards, none tipped);
            6 and 8 chose its amplitude and phase, the other sizes are held out
  trees     held-out trees of 5-7 modules (a seeded sample, not the ones defaults were chosen
            on) that move zero-shot (their own length in 20 s, upright): each to a goal 1 m
            away in a seeded direction, 120 s (target: at least 70% within 0.15 m)

Each robot's gait is calibrated once per floor on an unperturbed copy (runs/steer.py); the
runs are then closed loop on the modules' reports alone. Figures: mujoco as installed.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mujoco  # noqa: E402

from conro_mj.control import catalog as cat  # noqa: E402
from conro_mj.control.steering import IN_PLACE_RADIUS_M, IN_PLACE_RATE_DPS, SPINS  # noqa: E402
from conro_mj.robot import shapes  # noqa: E402
from conro_mj.runs import pipeline, steer  # noqa: E402
from conro_mj.runs.atlas import shapes_of  # noqa: E402
from conro_mj.topology.enumerate import from_configuration  # noqa: E402

FLOORS = (0.3, 1.0)
CHAINS = (12, 20, 40, 60)


def calibrated(assembly, friction):
    """A robot's bench calibration on a floor (runs/steer.py), or None (nothing to walk)."""
    sensed = pipeline.sense(assembly, friction=friction)
    found = pipeline.discover_links(sensed)
    chosen = pipeline.choose_gait(found, pipeline.identify(found))
    if chosen is None:
        return None
    gait, mapping, source = chosen
    lateral = steer.sides(found, gait, mapping, sensed.down)
    return steer.bench_calibration(assembly, gait, mapping, lateral, friction, source=source)


def heading_hold(robots, seeds, seconds, limit_deg, label):
    print(f"\n## Heading hold: {label}, {len(seeds)} perturbed starts per floor, {seconds:g} s "
          f"(target: within {limit_deg:g} deg)")
    print(f"{'robot':<12} {'floor':>5} {'worst deg':>9} {'mean deg':>8} {'within':>7} "
          f"{'m moved':>12} {'wall s':>7}")
    misses = []
    for name, asm in robots:
        for fr in FLOORS:
            t0 = time.perf_counter()
            cal = calibrated(asm, fr)
            offs, dist = [], []
            for s in seeds:
                run = steer.steer(asm, seconds, seed=s, friction=fr, calibration=cal)
                offs.append(abs(steer.wrap_deg(run.steering.final_heading_deg)))
                dist.append(run.walk.displacement_m)
                if offs[-1] > limit_deg or run.walk.tipped:
                    misses.append(f"{name} friction {fr} seed {s}: {offs[-1]:.1f} deg"
                                  + (" (tipped)" if run.walk.tipped else ""))
            ok = sum(o <= limit_deg for o in offs)
            print(f"{name:<12} {fr:>5} {max(offs):>9.2f} {sum(offs) / len(offs):>8.2f} "
                  f"{ok:>3}/{len(offs):<3} {min(dist):>5.2f}-{max(dist):<5.2f} "
                  f"{time.perf_counter() - t0:>7.1f}", flush=True)
    print("missed: " + ("; ".join(misses) if misses else "none"))
    return misses


def turning(robots):
    print("\n## Turning (bench calibration, friction 0.3): heading rates of the walking turn "
          "commands, and of the two spins (one side's swing reversed, the centre line's "
          "stilled); in place: at least "
          f"{IN_PLACE_RATE_DPS:g} deg/s, the centre of mass on a circle of at most "
          f"{IN_PLACE_RADIUS_M:g} m, upright")
    print(f"{'robot':<12} {'right deg/s':>11} {'left deg/s':>10} {'straight m/s':>12} "
          f"{'spin deg/s':>15} {'radius m':>13} {'in place deg/s':>15}")
    for name, asm in robots:
        cal = calibrated(asm, 0.3)
        lo, hi = cal.turn_range_dps
        v0 = cal.speed(0.0)
        spun = cal.in_place()
        where = " / ".join(f"{r:+.1f}" for r in sorted(spun.values())) if spun else "no"
        rates = " / ".join(f"{r:+.1f}" for r in cal.spin_rates_dps)
        radii = " / ".join(f"{cal.spin_radius_m(s):.3f}" for s in SPINS)
        print(f"{name:<12} {lo:>11.2f} {hi:>10.2f} {v0:>12.3f} {rates:>15} {radii:>13} "
              f"{where:>15}", flush=True)


def turning_trees(per_size, sizes=(5, 6, 7), seed=11):
    """Which trees turn in place: a seeded sample per size, each calibrated (friction 0.3)."""
    print(f"\n## Turning in place, trees: a seeded sample of {per_size} per size {sizes} "
          f"(seed {seed}), synthesized gaits")
    rng = random.Random(seed)
    for n in sizes:
        configs = shapes_of(n)
        spins = []
        for i in rng.sample(range(len(configs)), per_size):
            cal = calibrated(from_configuration(configs[i]), 0.3)
            spins.append(sorted(cal.in_place().values()) if cal is not None else [])
        both = sum(len(r) == 2 for r in spins)
        one = sum(len(r) == 1 for r in spins)
        rates = [abs(r) for rs in spins for r in rs]
        print(f"{n} modules: {both} of {per_size} turn in place both ways, {one} one way only"
              + (f"; rates {min(rates):.1f}-{max(rates):.1f} deg/s" if rates else ""),
              flush=True)


def goals(robots, directions, metres, seconds, friction=0.3):
    print(f"\n## Goals: {metres:g} m away in {len(directions)} directions, {seconds:g} s, "
          f"friction {friction} (target: within 0.15 m)")
    print(f"{'robot':<12} {'worst m':>7} {'mean m':>6} {'within':>7} {'mean s':>6} "
          f"{'tipped':>6}")
    misses = []
    for name, asm in robots:
        cal = calibrated(asm, friction)
        errs, secs, tipped = [], [], 0
        for k, deg in enumerate(directions):
            a = math.radians(deg)
            run = steer.steer(asm, seconds, goal=(metres * math.cos(a), metres * math.sin(a)),
                              seed=k + 1, friction=friction, calibration=cal)
            errs.append(run.steering.goal_error_m)
            secs.append(run.walk.seconds)
            tipped += bool(run.walk.tipped)
            if errs[-1] > 0.15:
                misses.append(f"{name} {deg:g} deg: {errs[-1]:.3f} m"
                              + ("" if run.steering.reached else " (not reached)"))
        ok = sum(e <= 0.15 for e in errs)
        print(f"{name:<12} {max(errs):>7.3f} {sum(errs) / len(errs):>6.3f} "
              f"{ok:>3}/{len(errs):<3} {sum(secs) / len(secs):>6.1f} {tipped:>6}", flush=True)
    print("missed: " + ("; ".join(misses) if misses else "none"))


def trees(per_size, sizes=(5, 6, 7), seed=7):
    print(f"\n## Held-out trees: a seeded sample of {per_size} per size {sizes} (seed {seed}); "
          f"those that move zero-shot, to a goal 1 m away (target: 70% within 0.15 m)")
    rng = random.Random(seed)
    reached = tried = 0
    for n in sizes:
        configs = shapes_of(n)
        picked = rng.sample(range(len(configs)), per_size)
        ok = moving = 0
        for i in picked:
            asm = from_configuration(configs[i])
            walked = pipeline.walk(asm, 20.0)
            w = walked.walk
            if w is None or not w.moved or w.tipped or not w.validity.physical:
                continue
            moving += 1
            cal = calibrated(asm, None)
            a = math.radians(rng.uniform(0, 360))
            run = steer.steer(asm, 120.0, goal=(math.cos(a), math.sin(a)), seed=i,
                              calibration=cal)
            ok += run.steering.goal_error_m <= 0.15
        print(f"{n} modules: {moving} of {per_size} move zero-shot; {ok} of them within "
              f"0.15 m of a goal 1 m away", flush=True)
        reached, tried = reached + ok, tried + moving
    print(f"all: {reached} of {tried} ({reached / max(tried, 1):.0%})")


def rings(sizes, seeds, seconds=20.0):
    from conro_mj.control.rolling import RingRoller
    from conro_mj.robot import module as mod

    print(f"\n## Rings rolled by feedback: {len(seeds)} perturbed starts, {seconds:g} s, "
          f"friction 0.3 (target: at least 3 diameters forwards, none tipped)")
    print(f"{'modules':>7} {'diameters':>17} {'m/s':>5} {'tipped':>6} {'physical':>8}")
    for n in sizes:
        runs = [pipeline.walk(shapes.loop(n), seconds, seed=s, controller=RingRoller(n)).walk
                for s in seeds]
        d = [w.distance_m / (n * mod.LENGTH / math.pi) for w in runs]
        speed = sum(w.speed_mps for w in runs) / len(runs)
        print(f"{n:>7} {min(d):>8.1f}-{max(d):<8.1f} {speed:>5.2f} "
              f"{sum(w.tipped for w in runs):>6} {sum(w.validity.physical for w in runs):>5}/"
              f"{len(runs)}", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sections = ["heading", "chains", "turning", "goals", "rings", "trees"]
    p.add_argument("--only", nargs="+", default=sections, choices=sections)
    p.add_argument("--quick", action="store_true")
    args = p.parse_args()
    print(f"mujoco {mujoco.__version__}")
    catalog = cat.load_catalog()
    robots = [(e.name, e.data.assembly) for e in
              sorted(catalog, key=lambda e: e.name)]
    seeds = list(range(1, 4 if args.quick else 11))
    if "heading" in args.only:
        heading_hold(robots, seeds, 60.0, 5.0, "catalog robots")
    if "chains" in args.only:
        chains = [(f"chain{n}", shapes.snake(n)) for n in (CHAINS[:2] if args.quick else CHAINS)]
        heading_hold(chains, seeds[:2] if not args.quick else seeds[:1], 60.0, 10.0,
                     "straight chains")
    if "turning" in args.only:
        turning(robots)
        turning_trees(4 if args.quick else 8)
    if "goals" in args.only:
        goals(robots, [0, 90, 180, 270] if args.quick else [45 * k for k in range(8)], 2.0,
              120.0)
    if "rings" in args.only:
        rings(range(4, 13), seeds[:2] if args.quick else seeds[:5])
    if "trees" in args.only:
        trees(4 if args.quick else 12)


if __name__ == "__main__":
    main()
