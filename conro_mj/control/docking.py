"""Guided docking: the latch tolerance (physics) and an IR-guided approach (controller).

Two halves with different rights:
- `latches.latch_tolerance` is the latch's mechanics: it reads the simulated geometry of the
  two faces (centres, frames) and the IR link, as pins entering holes would "read" them.
- `dock` here is the module's controller: it reads only IR strengths (through a `read`
  callable), the latch's yes/no (through `latched`) and, to aim first, the discovered
  structure and the joints' reported angles (an `aim.Aim`), and writes only the joint
  targets it was given. It never sees the plan (the assembly's docks) nor any pose: the
  tests hide them and it still docks.

What the controller hears (ASSUMPTION): before a link exists, only M's own receiver on its
active face (port 1) reading T's port-p emitter; once the IR pair is linked, T can tell M
what T's receiver reads of M's emitter, and the controller climbs both.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from conro_mj.control.aim import Aim
from conro_mj.physics.ir import IRSensor
from conro_mj.robot import module as mod

__all__ = [
    "DockParams", "DockResult", "Joint", "Reading", "angle_reader", "by_module", "curl_targets",
    "dock",
    "ir_reader", "lift_torques", "standing_curl_stages", "standing_rectangle",
]

Reading = tuple[float, float | None]  # (M hears T, T hears M or None before a link)
Joint = tuple[int, str]  # (module id, "yaw" | "pitch")


def ir_reader(sensor: IRSensor, sim, active: int, target: int, port: int
              ) -> Callable[[], Reading]:
    """The controller's ears: M's port-1 receiver hearing T's port-p emitter, and (once that
    pair is linked, as T's message over the link) T's receiver hearing M's emitter."""
    me, them = (active, mod.ACTIVE_PORT), (target, port)

    def read() -> Reading:
        heard = sensor.strength(sim.data, me, them)
        linked = heard > 0 and sensor.links(sim.data).across(*me) == them
        return heard, sensor.strength(sim.data, them, me) if linked else None

    return read


def angle_reader(sim, modules) -> Callable[[], dict[int, tuple[float, float]]]:
    """The modules' servo potentiometers: (yaw, pitch) rad of each of `modules`, for an
    `aim.Aim`."""
    index = {m: [sim.robot.modules[m].qpos[j] for j in mod.JOINTS] for m in modules}

    def read() -> dict[int, tuple[float, float]]:
        q = sim.data.qpos
        return {m: (float(q[i]), float(q[k])) for m, (i, k) in index.items()}

    return read


@dataclass
class DockParams:
    step_deg: float = mod.DOCK_STEP_DEG
    min_step_deg: float = mod.DOCK_MIN_STEP_DEG
    dwell_s: float = mod.DOCK_DWELL_S
    timeout_s: float = mod.DOCK_TIMEOUT_S
    scan_deg: float = mod.DOCK_SCAN_STEP_DEG
    scan_points: int = mod.DOCK_SCAN_POINTS
    pairs: bool = False  # also probe adjacent joints in opposition (measured: no better)
    wiggle_deg: tuple[float, ...] = mod.DOCK_WIGGLE_DEG  # () for none
    aim_standoffs_m: tuple[float, ...] = mod.DOCK_AIM_STANDOFFS_M
    aim_rounds: int = mod.DOCK_AIM_ROUNDS
    aim_hold_s: float = mod.DOCK_AIM_HOLD_S


@dataclass
class DockResult:
    """ok; simulated seconds the approach took; why it failed ("" on success); the best
    and last readings; the IR readings taken (`probes`, the aim's included) and their trace
    (t, M hears, T hears or None)."""

    ok: bool
    time_s: float
    reason: str
    best: Reading
    last: Reading
    probes: int
    trace: list[tuple[float, float, float | None]] = field(default_factory=list, repr=False)


def by_module(values: dict[Joint, float]) -> dict[int, dict[str, float]]:
    """{(module, joint): v} as Sim.set_targets takes it, {module: {joint: v}}."""
    out: dict[int, dict[str, float]] = {}
    for (m, j), v in values.items():
        out.setdefault(m, {})[j] = v
    return out


def _scan(step_deg: float, points: int) -> list[tuple[float, float]]:
    """Offsets (deg) of a square spiral of (2 * points + 1)^2 grid points, nearest first."""
    grid = [(a, b) for a in range(-points, points + 1) for b in range(-points, points + 1)]
    grid.sort(key=lambda g: (max(abs(g[0]), abs(g[1])), abs(g[0]) + abs(g[1]), g))
    return [(a * step_deg, b * step_deg) for a, b in grid[1:]]


def _score(a: Reading, b: Reading) -> tuple[float, float]:
    """Comparable scores of two readings: the mean log strength of both receivers when both
    readings have T's part, else M's alone (so a comparison never mixes the two)."""
    def one(r: Reading, both: bool) -> float:
        s = [r[0]] + ([r[1]] if both else [])
        return float(np.mean([math.log(x) if x > 0 else -1e9 for x in s]))
    both = a[1] is not None and b[1] is not None
    return one(a, both), one(b, both)


def dock(sim, joints: list[Joint], read: Callable[[], Reading], latched: Callable[[], bool],
         params: DockParams | None = None, aim: Aim | None = None) -> DockResult:
    """Climb the IR strength with `joints` until `latched()` says the latch can close, or
    time out; with an `aim`, first bring the face there by the robot's kinematics
    (control/aim.py: a standoff, contact, a slight press, each re-read and corrected).

    A pattern search: for each joint in turn, step its target by +-step (kept if the
    reading improves; then adjacent pairs in opposition likewise), halving the step after
    a sweep that found nothing better. Nothing heard at the start: a spiral scan of the
    first two joints until something is. Heard, then lost: back through the kept targets,
    newest first, until heard again. Stalled at the smallest step: a wiggle along each
    direction through DOCK_WIGGLE_DEG offsets, then the search goes on. Touches
    only `sim.set_targets`, `sim.step`, `sim.time` and the servo targets of `joints` (and
    of the aim's joints).
    """
    p = params or DockParams()
    dt = sim.model.opt.timestep
    per_tick = max(1, int(round(mod.SERVO_COMMAND_PERIOD / dt)))
    moved = list(dict.fromkeys(list(joints) + list(aim.joints if aim else ())))
    act = {j: sim.robot.modules[j[0]].actuator[j[1]] for j in moved}
    lo = {j: sim.model.actuator_actrange[a][0] for j, a in act.items()}
    hi = {j: sim.model.actuator_actrange[a][1] for j, a in act.items()}
    now = sim.targets()
    x = {j: float(now[a]) for j, a in act.items()}
    start = sim.time
    trace: list[tuple[float, float, float | None]] = []
    state = {"done": False}

    def hold(seconds: float) -> Reading | None:
        """Run with the current targets; None once the latch can close."""
        end = sim.time + seconds - 1e-9
        while sim.time < end:
            sim.step(per_tick)
            if latched():
                state["done"] = True
                return None
        r = read()
        trace.append((sim.time - start, r[0], r[1]))
        return r

    def go(values: dict[Joint, float]) -> Reading | None:
        sim.set_targets(by_module(values))
        return hold(p.dwell_s)

    def result(ok: bool, reason: str, last: Reading) -> DockResult:
        best = max(((t[1], t[2]) for t in trace), key=lambda r: r[0], default=(0.0, None))
        return DockResult(ok, sim.time - start, reason, best, last, len(trace), trace)

    base = hold(0.0) if not latched() else None
    if base is None:
        return result(True, "", read())
    rounds = [s for s in (p.aim_standoffs_m if aim is not None else ())
              for _ in range(p.aim_rounds)]
    ticks = max(1, int(round(p.aim_hold_s / 2 / mod.SERVO_COMMAND_PERIOD)))
    for standoff in rounds:
        goal, gap = aim.targets(x, standoff)
        if not goal or not math.isfinite(gap) or sim.time - start >= p.timeout_s:
            break  # nothing to aim by (a module fell silent, no docks join them): search
        was = {j: x[j] for j in goal}
        x.update({j: min(max(v, lo[j]), hi[j]) for j, v in goal.items()})
        # ramped over half the hold: a chain flung at the servos' full speed slides
        for k in range(1, ticks + 1):
            sim.set_targets(by_module({j: was[j] + k / ticks * (x[j] - was[j])
                                        for j in goal}))
            if hold(mod.SERVO_COMMAND_PERIOD) is None:
                return result(True, "", read())
            if sim.time - start >= p.timeout_s:
                break
        base = hold(p.aim_hold_s / 2)
        if base is None:
            return result(True, "", read())
    heard_any = base[0] > 0
    if not heard_any:  # nothing heard: scan the first two joints outwards until something is
        for offsets in _scan(p.scan_deg, p.scan_points):
            trial = {j: min(max(x[j] + math.radians(o), lo[j]), hi[j])
                     for j, o in zip(joints[:2], offsets, strict=False)}
            r = go(trial)
            if r is None:
                return result(True, "", read())
            if r[0] > 0:
                x.update(trial)
                base, heard_any = r, True
                kept = [dict(x)]
                break
            if sim.time - start >= p.timeout_s:
                break
        else:
            go({j: x[j] for j in joints[:2]})  # nothing anywhere: back to the start
    step = math.radians(p.step_deg)
    # each joint alone, then adjacent pairs in opposition (turn one way, the next the other:
    # the face turns or slides sideways with little change of distance, which gets a face
    # whose corner already touches out of the wedge)
    directions = [{j: 1.0} for j in joints]
    directions += [{a: 1.0, b: -1.0} for a, b in zip(joints, joints[1:], strict=False)]
    directions = directions if p.pairs else directions[: len(joints)]
    kept = [dict(x)] if heard_any else []  # targets where the target was heard, in order
    while sim.time - start < p.timeout_s:
        if heard_any and base[0] == 0:
            # lost it (e.g. the face slid past the other's edge, out of the cones): retrace
            # the kept targets, newest first, until the emitter is heard again
            while kept and base[0] == 0 and sim.time - start < p.timeout_s:
                x = dict(kept.pop())
                base = go(x)
                if base is None:
                    return result(True, "", read())
            step = max(step / 2, math.radians(p.min_step_deg))
            if base[0] == 0:  # nothing kept hears it: search from here (a `continue` here
                heard_any = False  # looped for ever without advancing the clock)
        improved = False
        for d in directions:
            for sign in (1.0, -1.0):
                trial = {j: min(max(x[j] + sign * c * step, lo[j]), hi[j]) for j, c in d.items()}
                if all(trial[j] == x[j] for j in d):
                    continue
                r = go(trial)
                if r is None:
                    return result(True, "", read())
                heard_any |= r[0] > 0
                new, old = _score(r, base)
                if new > old:
                    x.update(trial)
                    base, improved = r, True
                    kept.append(dict(x))
                    break
            else:  # neither direction helped: back to where it was
                r = go({j: x[j] for j in d})
                if r is None:
                    return result(True, "", read())
                base = r
        if not improved:
            if step <= math.radians(p.min_step_deg) + 1e-12 and p.wiggle_deg:
                # stalled: wiggle through growing offsets about the best targets (the latch
                # is watched all along, so passing through the tolerance is enough), then
                # go back and search on with a fresh step
                for d in directions:
                    for a in p.wiggle_deg:
                        for sign in (1.0, -1.0):
                            trial = {j: min(max(x[j] + sign * c * math.radians(a), lo[j]),
                                            hi[j]) for j, c in d.items()}
                            if go(trial) is None:
                                return result(True, "", read())
                    base = go({j: x[j] for j in d})
                    if base is None:
                        return result(True, "", read())
                step = math.radians(p.step_deg)
            else:
                step = max(step / 2, math.radians(p.min_step_deg))
    last = read()
    if not any(t[1] > 0 for t in trace):
        return result(False, f"no IR signal: the active face never heard the target's "
                      f"emitter in {p.timeout_s:g} s", last)
    return result(False, f"latch tolerance not reached in {p.timeout_s:g} s (best strength "
                  f"{max(t[1] for t in trace):.3g}, last {last[0]:.3g})", last)


def curl_targets(chain: list[int], standoff_deg: float = mod.CURL_STANDOFF_DEG, controlled: int = 3,
                 error_deg: dict[int, float] | None = None) -> dict[int, dict[str, float]]:
    """Open-loop targets that curl a belly-down snake into a flat ring: every yaw bent by
    360/n deg (the bends of a regular n-gon in the floor plane; pitch 0 keeps both end faces
    on the floor at the same height), the `controlled` modules nearest the head bent
    `standoff_deg` less so that the head stops short of the tail and the IR approach does the
    rest. `chain` runs tail to head; `error_deg` adds a per-module yaw error (a sloppy curl)."""
    n = len(chain)
    bend = 360.0 / n
    out = {}
    for k, m in enumerate(chain):
        yaw = bend - (standoff_deg if k >= n - controlled else 0.0)
        yaw += (error_deg or {}).get(m, 0.0)
        out[m] = {"yaw": math.radians(yaw), "pitch": 0.0}
    return out


def lift_torques(upright: int, top: int) -> tuple[float, float]:
    """Static estimates (N*m) of a standing curl's two lifts on one side: the top corner
    raising `top` modules lying straight from the floor to the vertical, then the bottom
    corner raising `upright` modules with those `top` ones standing at their far end. Each
    lifted part taken horizontal, as the lift starts (the worst moment), modules as point
    masses at their centres, LENGTH apart."""
    w = mod.MASS * -mod.GRAVITY[2] * mod.LENGTH
    return w * top * top / 2, w * (upright * upright / 2 + top * upright)


def standing_rectangle(n: int, torque: float = mod.SERVO_TORQUE
                       ) -> tuple[int, int, int, int] | None:
    """The standing rectangle a belly-down n-chain can curl into in pitch with every lift
    within `torque` (lift_torques): (bottom, upright, tail_top, head_top) module counts,
    the tail and the head meeting face to face on the top side, which is as long as the
    bottom; of those that fit, the one whose heaviest lift is lightest. None when no
    rectangle fits (n odd, too short, or every lift too heavy for the servos)."""
    if n % 2:
        return None
    best = None
    for bottom in range(2, n // 2):
        upright = n // 2 - bottom
        for tail_top in range(1, bottom):
            head_top = bottom - tail_top
            peak = max(max(lift_torques(upright, k)) for k in (tail_top, head_top))
            if peak <= torque and (best is None or peak < best[0]):
                best = (peak, (bottom, upright, tail_top, head_top))
    return None if best is None else best[1]


def standing_curl_stages(chain: list[int], corner_deg: float = mod.STAND_CORNER_DEG,
                         torque: float = mod.SERVO_TORQUE
                         ) -> list[tuple[float, dict[int, dict[str, float]]]] | None:
    """Open-loop stages that curl a belly-down snake into a ring standing like a wheel, the
    standing_rectangle its servos can lift (with 0.22 N*m only six modules' 2L x L: the two
    middle modules on the floor, one upright each side, the head and the tail across the
    top); None when none fits. Each stage: (ramp seconds, pitch targets of the modules it
    moves). First the top corners bend, each lifting its top part (0.06 N*m for one
    module), then the two corners by the floor, each lifting an upright with its top part
    (0.18 N*m for one and one: the heaviest lift, where a hexagon's three-module half
    needs 0.4 N*m, measured). `chain` runs tail to head; pitch joint k bends the junction
    of modules k and k + 1."""
    shape = standing_rectangle(len(chain), torque)
    if shape is None:
        return None
    bottom, upright, tail_top, _ = shape
    c = -math.radians(corner_deg)
    tail_foot = tail_top + upright - 1  # the junction's index along the chain
    head_foot = tail_foot + bottom
    ends = {chain[tail_top - 1]: c, chain[head_foot + upright]: c}
    floor = {chain[tail_foot]: c, chain[head_foot]: c}
    return [(mod.STAND_ENDS_S, ends), (mod.STAND_LIFT_S, floor)]
