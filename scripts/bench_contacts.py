"""What stiff contacts cost and buy: penetration, end-stop overshoot, weld opening and wall
time per simulated second under several (time step, time constant) settings, side by side.

Each setting builds the catalog robots (and straight chains, for the large-robot step) with
every contact, end stop and weld at that time constant, and walks its gait through the whole
pipeline. "ms/sim s" is wall milliseconds per simulated second of the walk, all settings in
one run. The settings: MuJoCo's default softness on the former 2 ms step; two steps of 1 ms;
two steps of 0.5 ms (today's module.py); and for chains of LARGE_ROBOT_MODULES and more, the
5 ms step, where MuJoCo raises every time constant to two steps (10 ms).
Run: python scripts/bench_contacts.py [--seconds S] [--chains 20 40]
"""

from __future__ import annotations

import argparse
import time

from conro_mj.control import catalog as cat
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.runs import pipeline

DEFAULT_IMP = (0.9, 0.95, 0.001, 0.5, 2.0)  # MuJoCo's default solimp
SETTINGS = {  # name: (step s, time constant s, end stops' and welds' solimp)
    "default 2 ms": (0.002, 0.02, DEFAULT_IMP),
    "2 steps of 1 ms": (0.001, 0.002, mod.JOINT_LIMIT_SOLIMP),
    "2 steps of 0.5 ms": (mod.TIMESTEP, 2 * mod.TIMESTEP, mod.JOINT_LIMIT_SOLIMP),
}


def _apply(step: float, tc: float, imp) -> None:
    """Set module.py's numbers for the next builds (the benchmark's one knob)."""
    mod.TIMESTEP = step
    mod.CONTACT_SOLREF = mod.JOINT_LIMIT_SOLREF = mod.LOOP_WELD_SOLREF = (tc, 1.0)
    mod.JOINT_LIMIT_SOLIMP = mod.LOOP_WELD_SOLIMP = imp


def _walk(assembly, seconds, catalog) -> dict:
    t0 = time.perf_counter()
    w = pipeline.walk(assembly, seconds, catalog).walk
    wall = time.perf_counter() - t0
    v = w.validity
    return {"distance_m": w.distance_m, "floor_mm": v.max_floor_penetration_mm,
            "modules_mm": v.max_module_penetration_mm, "joint_deg": v.max_joint_overshoot_deg,
            "weld_mm": v.max_weld_gap_mm, "physical": v.physical,
            "ms_per_sim_s": 1000.0 * wall / seconds}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--chains", type=int, nargs="*", default=[20, 40])
    args = parser.parse_args(argv)
    catalog = cat.load_catalog()
    saved = (mod.TIMESTEP, mod.CONTACT_SOLREF, mod.JOINT_LIMIT_SOLREF, mod.LOOP_WELD_SOLREF,
             mod.JOINT_LIMIT_SOLIMP, mod.LOOP_WELD_SOLIMP)
    robots = [(e.name, e.data.assembly) for e in catalog]
    rows = []
    for setting, (step, tc, imp) in SETTINGS.items():
        _apply(step, tc, imp)
        for name, a in robots:
            rows.append({"setting": setting, "robot": name} | _walk(a, args.seconds, catalog))
    for n in args.chains:  # the large-robot step against today's small step
        for setting, (step, tc, imp) in (("5 ms (large)", (mod.LARGE_TIMESTEP, 0.002,
                                                            saved[4])),
                                          ("2 steps of 0.5 ms", SETTINGS["2 steps of 0.5 ms"])):
            _apply(step, tc, imp)
            a = shapes.snake(n)
            if setting != "5 ms (large)":
                mod.LARGE_ROBOT_MODULES, keep = n + 1, mod.LARGE_ROBOT_MODULES
            rows.append({"setting": setting, "robot": f"chain{n}"} | _walk(a, args.seconds,
                                                                             catalog))
            if setting != "5 ms (large)":
                mod.LARGE_ROBOT_MODULES = keep
    (mod.TIMESTEP, mod.CONTACT_SOLREF, mod.JOINT_LIMIT_SOLREF, mod.LOOP_WELD_SOLREF,
     mod.JOINT_LIMIT_SOLIMP, mod.LOOP_WELD_SOLIMP) = saved
    cols = ["setting", "robot", "distance_m", "floor_mm", "modules_mm", "joint_deg", "weld_mm",
            "physical", "ms_per_sim_s"]
    print(f"{args.seconds:g} s walks (mujoco's wall time per simulated second, this machine)")
    print("  ".join(f"{c:>18s}" for c in cols))
    for r in rows:
        print("  ".join(f"{(f'{r[c]:.3f}' if isinstance(r[c], float) else str(r[c])):>18s}"
                        for c in cols))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
