"""Throughput and scale benchmark: every figure a ratio measured side by side in one run.

Robots: catalog snake6 with its gait; 30- and 100-module snakes with the caterpillar gait of
`caterpillar` (a pitch wave, one role per module). Keys of the JSON (`--json`):

- `pipeline_vs_bare`: physics steps per second of the full pipeline (conro_mj.control.gait.run_gait
  driving the gait at 50 Hz, the IR layer recomputing links at 5 Hz as pipeline.walk does
  for a listener, a recording)
  over bare MuJoCo (mujoco.rollout, one thread) replaying the very same control sequence from
  the same state on the same compiled model: the median over `--repeat` rounds of the
  ratio between neighbouring passes (a round: bare, pipeline, bare, watch), since this
  machine's speed drifts by tens of percent over seconds.
- `watch_vs_bare`: the same with the firmware's topology watch running on the physics clock
  (watch.Watch advanced at every control update and run ahead to just before the next IR
  snapshot, fed every new snapshot: its probes and any re-discovery; the start discovery
  runs before the gait, as in pipeline.walk and in a scenario run), over the same bare
  rollout; `watch_rediscoveries` counts the discoveries
  a change report started during that gait (stray links must start none).
- `realtime_factor`: simulated seconds per wall second of that pipeline run (best pass).
- `ir_linear`: IR cost per module per call at 100 modules over that at 6 (<= ~1: linear).
- `key_vs_vf2pp`: time of conro_mj.topology.identification.canonical_key (both keys and the
  comparison) over networkx vf2pp on the same pair (bench_identify.bench_pair), 10, 100, 1000
  modules, for three kinds of configuration: random trees (the key's linear path, from the one
  free port 1), rings and random trees with extra links between free ports (about one per 10
  modules; the general path, a minimum over candidate roots). vf2pp runs on the matching graph
  (graphs.matching_graph): 4 port vertices per module plus one vertex per connection, about 5N
  vertices.
- `discovery_messages`: messages and hops of pipeline discovery over the paper's count for
  the same robot (see `paper_count`).

Usage: python scripts/bench.py [--json] [--seconds S] [--repeat N] [--clock wall|cpu].
Runs in about four minutes: short passes (5 s of gait) and many rounds (30, 12 and 6), since
a ratio between neighbouring passes is steadier the shorter they are.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import deque
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_identify import bench_pair  # noqa: E402
from bench_ir import per_call  # noqa: E402

from conro_mj.control import catalog as cat  # noqa: E402
from conro_mj.control.gait import Gait, JointWave, run_gait  # noqa: E402
from conro_mj.physics import latches  # noqa: E402
from conro_mj.physics.ir import IRSensor  # noqa: E402
from conro_mj.physics.sim import Sim  # noqa: E402
from conro_mj.robot import shapes  # noqa: E402
from conro_mj.robot.configuration import Configuration, Connection  # noqa: E402
from conro_mj.robot.model import build_model  # noqa: E402
from conro_mj.runs import pipeline  # noqa: E402
from conro_mj.sense.watch import Watch  # noqa: E402
from conro_mj.topology.enumerate import random_tree, relabelled, ring  # noqa: E402

SETTLE_S = 0.5
STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # incl. ctrl and the solver's warm start
PHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS  # what mujoco.rollout starts from


# A caterpillar for long snakes: with a wave of 3 modules a joint bending 30 degrees keeps
# every module within 25 degrees of level (measured on 30 modules, 10 s: 0.45 m, tilt 22 deg);
# the 6- and 8-module catalog waves bend up to 60 degrees, which arches a long chain past
# the 60 degree tipping line.
LONG_AMPLITUDE_DEG, LONG_PERIOD_S, LONG_LAG = 30.0, 0.6, 1 / 3


def with_extra_links(tree: Configuration, k: int, seed: int) -> Configuration:
    """The tree plus `k` stray links, each joining two random free ports of two modules (as
    IR links between faces that happen to meet): no longer a tree, so the general key path."""
    import random

    rng = random.Random(seed)
    ports = tree.ports()
    free = [(m, p) for m, ps in ports.items() for p, x in enumerate(ps, 1) if x is None]
    rng.shuffle(free)
    extra = []
    while len(extra) < k and len(free) >= 2:
        a = free.pop()
        b = next((f for f in free if f[0] != a[0]), None)
        if b is None:
            break
        free.remove(b)
        extra.append(Connection(a[0], a[1], b[0], b[1]))
    return Configuration(tree.modules, tree.connections + tuple(extra))


def caterpillar(n: int) -> tuple[dict[int, str], Gait]:
    """An n-module snake's roles and its caterpillar gait: a pitch wave travelling from the
    head to the tail, each module one lag behind the module in front."""
    names = ["tail"] + [f"segment_{k}" for k in range(2, n)] + ["head"]
    amp = math.radians(LONG_AMPLITUDE_DEG)
    roles = {name: {"pitch": JointWave(amp, 0.0, (-k * LONG_LAG) % 1.0)}
             for k, name in enumerate(names)}
    return dict(zip(range(1, n + 1), names, strict=True)), Gait(LONG_PERIOD_S, roles, "head")


def paper_count(config, host_module: int) -> tuple[int, int]:
    """The paper's discovery cost for a robot of N modules, as (messages, hops):

    - at power-up every module sends one GETID on each of its 4 ports: 4N messages, each one
      hop (the ID replies are not counted);
    - the host then sends one GETADJLIST to every module and gets one ADJLIST reply, both
      relayed along the module's source route: 2N messages, 2 * d(m) hops for module m, where
      d(m) = 1 (the host cable) + the number of docks between the host's module and m.
    So messages = 6N and hops = 4N + 2 * sum_m d(m). No losses, so no retries."""
    adj: dict[int, list[int]] = {m: [] for m in config.modules}
    for c in config.connections:
        adj[c.a].append(c.b)
        adj[c.b].append(c.a)
    depth = {host_module: 1}
    queue = deque([host_module])
    while queue:
        u = queue.popleft()
        for v in adj[u]:
            if v not in depth:
                depth[v] = depth[u] + 1
                queue.append(v)
    n = len(config.modules)
    return 6 * n, 4 * n + 2 * sum(depth.values())


def bench_robot(name: str, assembly, mapping, gait, seconds: float, repeat: int,
                clock=time.perf_counter) -> dict:
    """Pipeline vs bare rollout of the same controls, realtime factor, IR cost, discovery;
    `clock` times the passes (wall time, or time.process_time for CPU time)."""
    robot = build_model(assembly)
    model = robot.model
    sim = Sim(robot)
    sim.settle(SETTLE_S, check_every=SETTLE_S)
    settled = np.empty(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(model, sim.data, settled, STATE)
    physics = np.empty(mujoco.mj_stateSize(model, PHYSICS))
    mujoco.mj_getState(model, sim.data, physics, PHYSICS)
    warmstart = sim.data.qacc_warmstart.copy()
    acts = np.arange(model.nu)

    def restore():
        mujoco.mj_setState(model, sim.data, settled, STATE)
        mujoco.mj_forward(model, sim.data)
        sim.set_target_array(acts, sim.commands())

    def pipeline_pass():
        ir = IRSensor(robot, period=pipeline.IR_PERIOD_S)
        restore()
        t0 = clock()
        walk = run_gait(sim, gait, mapping, seconds,
                        on_control=lambda s, t, targets: ir.update(s.data))
        return clock() - t0, walk

    def watch_pass():
        """The pipeline with the firmware's topology watch on the physics clock: its events
        run up to the simulated time at every control update, fed each new IR snapshot."""
        ir = IRSensor(robot, period=pipeline.IR_PERIOD_S)
        restore()
        # the start discovery, as in pipeline.walk, before the gait (and the clock) starts
        w = Watch(ir.update(sim.data), robot.docked_ids, latches.latched(robot))
        while not w.history:
            w.advance(w.now + 0.1)
        offset = w.now
        t0 = clock()
        start = sim.time
        last = [None]

        def hook(s, t, targets):
            links = ir.update(s.data)
            if links is not last[0]:
                w.set_links(links)
                last[0] = links
            # nothing changes the firmware's world before the next IR snapshot: it runs
            # ahead to just before it, as in a scenario run (reconfigure.Run)
            w.advance(max(w.now, offset + s.time - start),
                      ahead=offset + links.time + ir.period - start - 1e-6)

        run_gait(sim, gait, mapping, seconds, on_control=hook)
        return clock() - t0, w

    # an untimed pass records the control of every physics step (and checks for NaN: Sim
    # raises PhysicsDiverged); bare MuJoCo then replays exactly these controls
    controls = []
    real_step = mujoco.mj_step

    def recording_step(m, d, nstep=1):
        controls.extend([d.ctrl.copy()] * nstep)
        real_step(m, d, nstep)

    mujoco.mj_step = recording_step
    try:
        _, walk = pipeline_pass()
    finally:
        mujoco.mj_step = real_step
    control = np.array(controls)[None]
    steps = control.shape[1]
    bare_data = mujoco.MjData(model)

    def bare_pass():
        t0 = clock()
        rollout.rollout([model], [bare_data], physics[None], control, nstep=steps,
                        initial_warmstart=warmstart[None], skip_checks=True)
        return clock() - t0

    # rounds of bare, pipeline, bare, watch passes: each ratio is taken between neighbouring
    # passes (the machine's speed drifts over seconds), its median over the rounds reported
    passes = {"pipe": [], "bare": [], "watch": []}
    pipe_ratio, watch_ratio = [], []
    for _ in range(repeat):
        b1, tp, b2, tw = bare_pass(), pipeline_pass()[0], bare_pass(), watch_pass()[0]
        passes["pipe"].append(tp)
        passes["bare"] += [b1, b2]
        passes["watch"].append(tw)
        pipe_ratio.append(min(b1, b2) / tp)
        watch_ratio.append(b2 / tw)
    t_pipe, t_bare = min(passes["pipe"]), min(passes["bare"])
    _, watch = watch_pass()
    switches = sum(r.reason == "change" for r in watch.history)
    restore()
    ir = IRSensor(robot)
    links = ir.links(sim.data)
    ir_call = per_call(lambda: ir.links(sim.data), 30)
    found = pipeline.discover_links(pipeline.Sensed(robot, sim, links))
    host = robot.assembly.host.module
    paper_msgs, paper_hops = paper_count(robot.assembly.configuration(), host)
    n = len(robot.docked_ids)
    return {
        "robot": name, "modules": n, "timestep_s": model.opt.timestep, "steps": steps,
        "pipeline_steps_per_s": steps / t_pipe, "bare_steps_per_s": steps / t_bare,
        "pipeline_vs_bare": float(np.median(pipe_ratio)), "realtime_factor": seconds / t_pipe,
        "watch_vs_bare": float(np.median(watch_ratio)), "watch_rediscoveries": switches,
        "bare_realtime_factor": seconds / t_bare, "distance_m": walk.distance_m,
        "tipped": walk.tipped, "ir_call_us": ir_call * 1e6, "ir_us_per_module": ir_call * 1e6 / n,
        "links": len(links.pairs()),
        "discovery": {"messages": found.messages, "hops": found.hops,
                      "paper_messages": paper_msgs, "paper_hops": paper_hops,
                      "messages_ratio": found.messages / paper_msgs,
                      "hops_ratio": found.hops / paper_hops, "complete": found.complete},
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true")
    p.add_argument("--seconds", type=float, default=5.0, help="simulated s of gait per pass")
    p.add_argument("--repeat", type=int, default=6, help="rounds of timed passes")
    p.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                   help="time passes by wall clock or by the process's CPU time (which a "
                        "shared machine's preemption does not inflate)")
    args = p.parse_args(argv)
    start = time.perf_counter()
    catalog = cat.load_catalog()
    snake6 = cat.find(catalog, "snake6")
    robots = [("snake6", snake6.assembly, snake6.roles, snake6.gait)]
    for n in (30, 100):
        mapping, gait = caterpillar(n)
        robots.append((f"snake{n}", shapes.snake(n), mapping, gait))
    # small robots' passes are short and the most exposed to machine noise: more of them
    extra = {"snake6": 5, "snake30": 2, "snake100": 1}  # x --repeat rounds
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    rows = [bench_robot(*r, seconds=args.seconds, repeat=args.repeat * extra[r[0]],
                        clock=clock)
            for r in robots]
    keys = []
    for n in (10, 100, 1000):
        tree = random_tree(n, n)
        cases = {"tree": tree, "ring": ring(n),
                 "tree+links": with_extra_links(tree, max(1, n // 10), n)}
        for kind, config in cases.items():
            r = bench_pair(f"{kind} {n}", config, relabelled(config, 1), 3)
            keys.append({"case": kind, "modules": n, "key_s": r["key_s"],
                         "vf2pp_s": r["vf2pp_s"], "key_vs_vf2pp": r["key_s"] / r["vf2pp_s"]})
    by_n = {r["modules"]: r for r in rows}
    out = {
        "pipeline_vs_bare": {str(r["modules"]): round(r["pipeline_vs_bare"], 3) for r in rows},
        "watch_vs_bare": {str(r["modules"]): round(r["watch_vs_bare"], 3) for r in rows},
        "realtime_factor": {str(r["modules"]): round(r["realtime_factor"], 3) for r in rows},
        "ir_linear": round(by_n[100]["ir_us_per_module"] / by_n[6]["ir_us_per_module"], 3),
        "key_vs_vf2pp": {f"{k['case']} {k['modules']}": round(k["key_vs_vf2pp"], 4)
                         for k in keys},
        "discovery_messages": {str(r["modules"]): {
            "messages": round(r["discovery"]["messages_ratio"], 3),
            "hops": round(r["discovery"]["hops_ratio"], 3)} for r in rows},
        "robots": rows, "identify": keys,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{'robot':>9} {'dt ms':>6} {'pipe/bare':>10} {'watch/bare':>11} {'RTF':>6} "
          f"{'bare RTF':>9} {'dist m':>7} {'tipped':>7} {'IR us/mod':>10} {'msgs/paper':>11} "
          f"{'hops/paper':>11}")
    for r in rows:
        d = r["discovery"]
        print(f"{r['robot']:>9} {r['timestep_s'] * 1e3:>6.1f} {r['pipeline_vs_bare']:>10.3f} "
              f"{r['watch_vs_bare']:>11.3f} {r['realtime_factor']:>6.2f} "
              f"{r['bare_realtime_factor']:>9.2f} "
              f"{r['distance_m']:>7.3f} {str(r['tipped']):>7} {r['ir_us_per_module']:>10.1f} "
              f"{d['messages_ratio']:>11.3f} {d['hops_ratio']:>11.3f}")
    print(f"IR cost per module, 100 vs 6 modules: {out['ir_linear']}")
    print(f"{'case':>10} {'modules':>8} {'key ms':>9} {'vf2pp ms':>9} {'key/vf2pp':>10}")
    for k in keys:
        print(f"{k['case']:>10} {k['modules']:>8} {k['key_s'] * 1e3:>9.3f} "
              f"{k['vf2pp_s'] * 1e3:>9.3f} {k['key_vs_vf2pp']:>10.4f}")
    print(f"wall {out['wall_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
