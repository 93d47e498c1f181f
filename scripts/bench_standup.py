"""After the snake closes its loop: is it identified as a ring, can it stand up and roll?

For each seed: the 6-snake curls, docks by IR (as scripts/bench_docking.py), the latch is
closed by an EMULATION (a weld equality compiled into the model inactive and switched on
when docking.dock reports the tolerance; the real latch is someone else's work), the IR
links are re-read and discovery + identification run on them (the ring's structure, as the
synthesis sees it). Then the stand-up attempt: the ring's joints ramp from the flat curl
(yaw 360/n, pitch 0) to the standing ring's pose (yaw 0, pitch -360/n, as shapes.loop and
catalog/loop8 pose it) in RAMP_S, and a synthesized ring gait (RING6_PARAMS) runs ROLL_S.
"standing": the ring's plane (fitted to the module centres) within 30 deg of the vertical.

Then the curl that does stand: docking.standing_curl_stages (a 2L x L rectangle curled in
pitch from the belly-down snake), the IR dock on the pitch joints, the emulated latch and
ROLL_S of the ring gait. Then the hexagon curled in pitch (lifting its ends first, as a
ring standing like a wheel would need) with servo torque limits scaled from 0.22 N*m
upward (the gain scaled alike): which torque lets it close standing. And, for reference,
what a standing ring (shapes.loop(6), built standing) rolls in ROLL_S with the
synthesized ring gait.

    python scripts/bench_standup.py [--seeds 10]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_docking import curled_snake  # noqa: E402

from conro_mj.control import catalog as cat  # noqa: E402
from conro_mj.control import docking, synthesis  # noqa: E402
from conro_mj.control.gait import run_gait  # noqa: E402
from conro_mj.physics import latches  # noqa: E402
from conro_mj.physics.ir import IRSensor  # noqa: E402
from conro_mj.physics.sim import Sim  # noqa: E402
from conro_mj.robot import geometry, shapes  # noqa: E402
from conro_mj.robot import module as mod  # noqa: E402
from conro_mj.robot.model import _pose_attrs, build_model, compile_mjcf  # noqa: E402
from conro_mj.runs.pipeline import perturb_start  # noqa: E402
from conro_mj.sense.discovery import run_discovery  # noqa: E402
from conro_mj.topology import identification as ident  # noqa: E402

RAMP_S = 2.0
HOLD_S = 2.0
ROLL_S = 20.0
N = 6


def with_latch_weld(robot, active: int, passive: int, port: int):
    """LATCH EMULATION (scripts only): the robot recompiled with an inactive weld from
    `active`'s active connector to `passive`'s docking segment at the dock pose."""
    m = robot.model
    b1 = robot.mjcf_model.find("body", m.body(robot.modules[active].body["active"]).name)
    seg = geometry.SEGMENT_OF_PORT[port]
    b2 = robot.mjcf_model.find("body", m.body(robot.modules[passive].body[seg]).name)
    pose = _pose_attrs(geometry.dock_pose(mod.ACTIVE_PORT, "belly-down", port))
    robot.mjcf_model.equality.add("weld", name="latch_emulation", body1=b1, body2=b2,
                                  relpose=pose["pos"] + pose["quat"],
                                  solref=mod.LOOP_WELD_SOLREF, active=False)
    return dataclasses.replace(robot, model=compile_mjcf(robot.mjcf_model))


def ring_tilt_deg(sim, chain) -> float:
    """Angle of the ring's plane from the vertical: 0 standing like a wheel, 90 lying."""
    c = np.array([sim.module_pose(k)[:3, 3] for k in chain])
    normal = np.linalg.svd(c - c.mean(axis=0))[2][2]
    return math.degrees(math.asin(min(1.0, abs(normal[2]))))


def one_run(seed: int, catalog) -> dict:
    sim, ir, chain = curled_snake(N, seed, welded=with_latch_weld)
    head, tail = chain[-1], chain[0]
    res = docking.dock(sim, [(m, "yaw") for m in chain[::-1][:3]],
                       docking.ir_reader(ir, sim, head, tail, 3),
                       lambda: latches.latch_tolerance(sim, head, tail, 3, ir)[0])
    out = {"seed": seed, "docked": res.ok, "dock_s": res.time_s}
    if not res.ok:
        return out
    sim.data.eq_active[0] = 1  # the (emulated) latch closes
    sim.run(0.3)
    found = run_discovery(ir.links(sim.data), chain)
    config = found.configuration()
    who = ident.identify(found, catalog, down=sim.tilt())
    made = ring_gait(config, tuned=True)
    out.update(identified=who.match, ring=made.structure.ring,
               modules=len(config.modules), links=len(config.connections))
    bend = math.radians(360.0 / N)
    t0 = sim.time
    com0 = sim.com()[2]
    while sim.time - t0 < RAMP_S:
        f = min(1.0, (sim.time - t0) / RAMP_S)
        sim.set_targets({k: {"yaw": (1 - f) * bend, "pitch": -f * bend} for k in chain})
        sim.step(10)
    sim.run(HOLD_S)
    out.update(tilt_deg=ring_tilt_deg(sim, chain), com_mm=sim.com()[2] * 1000,
               com0_mm=com0 * 1000)
    out["standing"] = out["tilt_deg"] < 30
    walk = run_gait(sim, made.gait, made.roles, ROLL_S)
    out.update(roll_m=walk.distance_m, roll_disp_m=walk.displacement_m,
               tilt_after_deg=ring_tilt_deg(sim, chain))
    return out


def standing_curl_run(seed: int, catalog) -> dict:
    """The curl that stands: docking.standing_curl_stages (a 2L x L rectangle in pitch),
    the IR controller on the pitch joints of the head and the two modules behind it (a fine
    +-4 deg scan: the curl leaves the faces touching), the emulated latch, discovery, and
    ROLL_S of the ring gait (the targets jump from the rectangle to the gait's hexagon,
    slew-limited)."""
    robot = with_latch_weld(build_model(shapes.snake(N, host=(1, 4))), N, 1, 3)
    sim = Sim(robot)
    perturb_start(sim, seed)
    sim.settle(0.3)
    ir = IRSensor(robot)
    chain = list(range(1, N + 1))
    head, tail = chain[-1], chain[0]
    t0 = sim.time
    current = {k: 0.0 for k in chain}
    for seconds, goal in docking.standing_curl_stages(chain):
        start, s0 = dict(current), sim.time
        while sim.time - s0 < seconds + 0.5:
            f = min(1.0, (sim.time - s0) / seconds)
            current.update({k: start[k] + f * (v - start[k]) for k, v in goal.items()})
            sim.set_targets({k: {"yaw": 0.0, "pitch": v} for k, v in current.items()})
            sim.step(10)
    curl_s = sim.time - t0
    before = latches.latch_tolerance(sim, head, tail, 3, ir)
    res = docking.dock(sim, [(head, "pitch"), (chain[-2], "pitch"), (chain[-3], "pitch")],
                       docking.ir_reader(ir, sim, head, tail, 3),
                       lambda: latches.latch_tolerance(sim, head, tail, 3, ir)[0],
                       docking.DockParams(scan_deg=1.0, step_deg=1.0))
    out = {"seed": seed, "curl_s": curl_s, "start_mm": before[1], "start_deg": before[2],
           "docked": res.ok, "dock_s": res.time_s, "tilt_deg": ring_tilt_deg(sim, chain)}
    if not res.ok:
        return out
    sim.data.eq_active[0] = 1  # the (emulated) latch closes
    sim.run(0.3)
    found = run_discovery(ir.links(sim.data), chain)
    made = ring_gait(found.configuration(), tuned=True)
    out["ring"] = made.structure.ring
    walk = run_gait(sim, made.gait, made.roles, ROLL_S)
    out.update(roll_m=walk.displacement_m, tipped=walk.tipped,
               tilt_after_deg=ring_tilt_deg(sim, chain))
    return out


def pitch_curl(torque: float, seed: int = 0, seconds: float = 8.0) -> dict:
    """The other start: a belly-down snake curls in pitch, ends first, servos at `torque`."""
    robot = build_model(shapes.snake(N, host=(1, 4)))
    scale = torque / mod.SERVO_TORQUE
    robot.model.actuator_forcerange[:] = [-torque, torque]
    robot.model.actuator_gainprm[:, 0] *= scale
    robot.model.actuator_biasprm[:, 1] *= scale
    sim = Sim(robot)
    perturb_start(sim, seed)
    sim.settle(0.3)
    chain = list(range(1, N + 1))
    bend = math.radians(360.0 / N)
    peak = np.zeros(robot.model.nu)
    t0 = sim.time
    while sim.time - t0 < seconds + 2.0:
        t = sim.time - t0
        targets = {}
        for i, k in enumerate(chain):
            delay = min(i, N - 1 - i) * seconds / N  # the ends first, the middle last
            f = min(1.0, max(0.0, (t - delay) / (seconds / 2)))
            targets[k] = {"yaw": 0.0, "pitch": -f * bend}
        sim.set_targets(targets)
        sim.step(10)
        peak = np.maximum(peak, np.abs(sim.data.actuator_force))
    pitch = [robot.modules[k].actuator["pitch"] for k in chain]
    ok, centre, angle = latches.latch_tolerance(sim, chain[-1], chain[0], 3)
    return {"torque": torque, "closed": ok, "centre_mm": centre, "angle_deg": angle,
            "com_mm": sim.com()[2] * 1000, "tilt_deg": ring_tilt_deg(sim, chain),
            "peak": [float(x) for x in peak[pitch]]}


# The default synthesized ring gait (one wave around the ring) rocks a 6-ring in place; two
# waves the other way round roll it (found by an 18-point sweep of amplitude 15/25/35 deg,
# waves -1/+1/-2, period 0.6/1.2 s over 10 s; this is the best of them).
RING6_PARAMS = {"ring_pitch_deg": 25.0, "ring_waves": -2.0, "period_s": 0.6}


def ring_gait(config, tuned: bool):
    params = dataclasses.replace(synthesis.SynthParams(), **RING6_PARAMS) if tuned else None
    return synthesis.synthesize(config, params)


def standing_ring_roll(tuned: bool) -> float:
    """|COM displacement| (m) in ROLL_S of a ring built standing (shapes.loop(N))."""
    robot = build_model(shapes.loop(N))
    sim = Sim(robot)
    sim.settle(0.5)
    made = ring_gait(robot.assembly.configuration(), tuned)
    return run_gait(sim, made.gait, made.roles, ROLL_S).displacement_m


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    catalog = cat.load_catalog()
    runs = [one_run(s, catalog) for s in range(args.seeds)]
    docked = [r for r in runs if r["docked"]]
    print(f"flat curl, IR dock, emulated latch, ramp to the standing pose in {RAMP_S:g} s, "
          f"{ROLL_S:g} s of the ring gait; n = {N}")
    print(f"{'seed':>4} {'docked':>6} {'dock s':>6} {'ident':>8} {'ring':>5} "
          f"{'tilt deg':>8} {'COM mm':>11} {'stands':>6} {'roll m':>7} {'moved m':>7}")
    for r in runs:
        if not r["docked"]:
            print(f"{r['seed']:>4} {'no':>6} {r['dock_s']:>6.1f}")
            continue
        print(f"{r['seed']:>4} {'yes':>6} {r['dock_s']:>6.1f} {str(r['identified']):>8} "
              f"{str(r['ring']):>5} {r['tilt_deg']:>8.1f} "
              f"{r['com0_mm']:>5.1f}->{r['com_mm']:<5.1f} {str(r['standing']):>6} "
              f"{r['roll_m']:>7.3f} {r['roll_disp_m']:>7.3f}")
    if docked:
        print(f"docked {len(docked)}/{len(runs)}, identified as a ring "
              f"{sum(r['ring'] for r in docked)}/{len(docked)}, standing "
              f"{sum(r['standing'] for r in docked)}/{len(docked)}, median roll "
              f"{statistics.median(r['roll_m'] for r in docked):.3f} m in {ROLL_S:g} s")
    print("\nthe standing curl (docking.standing_curl_stages: a 2L x L rectangle in pitch), "
          "IR dock on the pitch joints, emulated latch, ring gait")
    print(f"{'seed':>4} {'curl s':>6} {'start mm':>8} {'deg':>5} {'docked':>6} {'dock s':>6} "
          f"{'tilt':>5} {'ring':>5} {'roll m':>7} {'tipped':>6} {'tilt after':>10}")
    stood = [standing_curl_run(s, catalog) for s in range(args.seeds)]
    for r in stood:
        print(f"{r['seed']:>4} {r['curl_s']:>6.1f} {r['start_mm']:>8.1f} {r['start_deg']:>5.1f} "
              f"{str(r['docked']):>6} {r['dock_s']:>6.1f} {r['tilt_deg']:>5.1f} "
              + (f"{str(r['ring']):>5} {r['roll_m']:>7.2f} {str(r['tipped']):>6} "
                 f"{r['tilt_after_deg']:>10.1f}" if r["docked"] else ""))
    ok = [r for r in stood if r["docked"]]
    if ok:
        print(f"docked standing {len(ok)}/{len(stood)}, median roll "
              f"{statistics.median(r['roll_m'] for r in ok):.2f} m in {ROLL_S:g} s, upright "
              f"after {sum(r['tilt_after_deg'] < 30 for r in ok)}/{len(ok)}")
    print("\nthe other start: a belly-down snake curling in pitch (ends first, 8 s), "
          "servo torque limit scaled")
    print(f"{'N*m':>5} {'closed':>6} {'centre mm':>9} {'angle':>6} {'COM mm':>6} "
          f"{'tilt':>5}  peak pitch torque per module, tail to head (N*m)")
    for torque in (0.22, 0.3, 0.4, 0.5):
        c = pitch_curl(torque)
        print(f"{torque:>5.2f} {str(c['closed']):>6} {c['centre_mm']:>9.1f} "
              f"{c['angle_deg']:>6.1f} {c['com_mm']:>6.1f} {c['tilt_deg']:>5.1f}  "
              + " ".join(f"{x:.3f}" for x in c["peak"]))
    print(f"\na ring built standing (shapes.loop({N})) moves {standing_ring_roll(False):.3f} m "
          f"in {ROLL_S:g} s with the default synthesized ring gait, "
          f"{standing_ring_roll(True):.3f} m with {RING6_PARAMS}")
    print(f"({time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
