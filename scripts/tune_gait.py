"""Tune a catalog robot's gait for speed along its heading, in MuJoCo (seeded, repeatable).

An evolution strategy over every wave parameter of the gait (period, and per role and joint
amplitude, offset, phase), starting from the gait in the catalog file. A candidate scores
its centre-of-mass distance along the heading over `--seconds` of simulated time, minus
penalties for tipping over, for a body tilting past 45 degrees, for leaving the heading by
more than 10 degrees (at the end, or as a sideways excursion on the way) and for
interpenetration. `--write` stores the best gait back into
the catalog file.

    python scripts/tune_gait.py quadruped --evals 300 --seconds 8 --write
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time

import numpy as np

from conro_mj import catalog as cat
from conro_mj import module as mod
from conro_mj.gait import run_gait
from conro_mj.model import build_model
from conro_mj.sim import PhysicsDiverged, Sim

SETTLE_S = 1.0
TILT_MARGIN_DEG = 45.0
HEADING_MARGIN_DEG = 10.0


def params_of(gait_json: dict) -> tuple[np.ndarray, list, np.ndarray, np.ndarray]:
    """Flatten a gait's JSON into (vector, slots, lower bounds, upper bounds)."""
    x, slots, lo, hi = [gait_json["period_s"]], [("period_s",)], [0.3], [2.0]
    for role in sorted(gait_json["roles"]):
        for joint in mod.JOINTS:
            wave = gait_json["roles"][role].get(joint, {})
            r = mod.JOINT_RANGE_DEG[joint][1]
            for key, (a, b) in (("amplitude_deg", (-r, r)), ("offset_deg", (-r, r)),
                                ("phase", (-10.0, 10.0))):
                x.append(wave.get(key, 0.0))
                slots.append((role, joint, key))
                lo.append(a)
                hi.append(b)
    return np.array(x, float), slots, np.array(lo), np.array(hi)


def gait_of(template: dict, x: np.ndarray, slots: list) -> dict:
    """The gait JSON with the vector's values in its slots (waves kept in joint range)."""
    g = copy.deepcopy(template)
    g["period_s"] = round(float(x[0]), 4)
    for value, slot in zip(x[1:], slots[1:], strict=True):
        role, joint, key = slot
        g["roles"].setdefault(role, {}).setdefault(joint, {})[key] = round(float(value), 3)
    for joints in g["roles"].values():
        for joint, w in joints.items():
            r = mod.JOINT_RANGE_DEG[joint][1]
            a, o = abs(w.get("amplitude_deg", 0.0)), w.get("offset_deg", 0.0)
            if a + abs(o) > r:
                w["amplitude_deg"] = round(math.copysign(max(0.0, r - abs(o)),
                                                        w.get("amplitude_deg", 0.0)), 3)
            w["phase"] = round(w.get("phase", 0.0) % 1.0, 4)
    return g


def score(spec: cat.RobotSpec, robot, gait_json: dict, seconds: float) -> tuple[float, dict]:
    gait = cat.parse_gait(gait_json, set(spec.roles.values()), "candidate")
    sim = Sim(robot)
    sim.settle(SETTLE_S)
    try:
        r = run_gait(sim, gait, spec.roles, seconds)
    except PhysicsDiverged:
        return -10.0, {}
    s = r.distance_m
    if r.tipped:
        s -= 1.0
    if r.max_tilt_deg > TILT_MARGIN_DEG:  # keep well clear of the 60 degree tipping line
        s -= r.displacement_m * (r.max_tilt_deg - TILT_MARGIN_DEG) / 15
    # A path that wanders off and comes back is not straight: judge the worst of the final
    # heading error and the sideways excursion seen from the start.
    stray = math.degrees(math.atan2(r.max_lateral_m, max(r.distance_m, 0.05)))
    off = max(r.heading_error_deg, stray)
    if off > HEADING_MARGIN_DEG:
        s -= r.displacement_m * (off - HEADING_MARGIN_DEG) / 30
    if r.max_interpenetration_m > 0.001:
        s -= 0.5
    info = {"distance_m": round(r.distance_m, 3),
            "heading_error_deg": round(r.heading_error_deg, 1),
            "lateral_m": round(r.max_lateral_m, 3), "tilt_deg": round(r.max_tilt_deg, 1),
            "tipped": r.tipped, "cot": round(float(r.cost_of_transport), 2)}
    return s, info


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("name", help="catalog entry")
    p.add_argument("--evals", type=int, default=200)
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--sigma", type=float, default=0.08, help="step size, fraction of range")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--write", action="store_true", help="store the best gait in the file")
    args = p.parse_args(argv)
    catalog = cat.load_catalog()
    spec = cat.find(catalog, args.name)
    raw = json.loads(spec.path.read_text())
    robot = build_model(spec.assembly)
    x, slots, lo, hi = params_of(raw["gait"])
    span = hi - lo
    rng = np.random.default_rng(args.seed)
    best_s, best_info = score(spec, robot, raw["gait"], args.seconds)
    print(f"start: {best_s:.3f} {best_info}", flush=True)
    sigma = args.sigma
    t0 = time.time()
    successes = 0
    for k in range(1, args.evals + 1):
        y = np.clip(x + sigma * span * rng.standard_normal(len(x)), lo, hi)
        s, info = score(spec, robot, gait_of(raw["gait"], y, slots), args.seconds)
        if s > best_s:
            x, best_s, best_info = y, s, info
            successes += 1
            print(f"{k:4d} sigma {sigma:.3f}: {best_s:.3f} {best_info}", flush=True)
        if k % 20 == 0:  # 1/5th success rule
            sigma *= 1.5 if successes > 4 else 0.8
            sigma = min(max(sigma, 0.005), 0.3)
            successes = 0
    print(f"best {best_s:.3f} {best_info} after {args.evals} evals, {time.time() - t0:.0f} s")
    if args.write:
        raw["gait"] = gait_of(raw["gait"], x, slots)
        spec.path.write_text(json.dumps(raw, indent=1) + "\n")
        print(f"wrote {spec.path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
