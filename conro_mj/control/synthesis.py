"""Gait synthesis from a configuration's structure alone (role-based control, Stoy/Shen/Will).

`analyse` reads a Configuration (what discovery found, never a plan) and derives a spine, the
limbs hanging off it with their side and place along the spine, and a forward heading, by
structure alone (ties broken by the canonical order). `synthesize` fills role templates with a
small shared parameter vector (`SynthParams`): spine modules carry a travelling wave whose
phase lags along the spine, limbs a step cycle (lift/plant with the pitch joint, swing with the
yaw joint) whose phase follows their place on the spine and their side (a long limb's further
modules step too, smaller), a ring rolls with a travelling wave of its pitch joints, and a long
straight chain sidewinds (yaw and pitch waves a quarter cycle apart). A shape's mirror image
gets the mirrored gait.

Structure: a module is a segment between two junctions, its passive cube (ports 2-4, with
the active ends docked into it) and its active end. The spine is the path of segments with
the best score (modules less TURN_PENALTY per junction where it turns 90 degrees), so a
chain through port 3 and two modules docked into the ports 2 and 4 of one cube both run
straight; limbs are the subtrees off its junctions. A chain-shaped robot runs along its
spine the way that leaves the limbs behind.

Physics used (all modules belly-down, joints straight, so every module lies flat): a module's
pitch axis is horizontal (+y), its yaw axis vertical. A module lying along the heading bends
in the vertical plane of travel with its pitch (the caterpillar wave); one lying across it
lifts what is beyond it with its pitch (measured: positive pitch plants a side-docked limb
and raises the body) and, with its foot planted, pushes the spine along its +y with positive
yaw (measured), which sets each limb's swing sign.

Longer than 500 lines on purpose: the structure analysis and the templates it feeds are
read together (each template depends on how `analyse` lays the modules out).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields, replace

import numpy as np

from conro_mj.control.gait import Gait, JointWave
from conro_mj.robot import module as mod
from conro_mj.robot.configuration import Configuration
from conro_mj.topology.identification import canonical_form

__all__ = ["Limb", "Structure", "SynthParams", "Synthesized", "analyse", "mirror", "synthesize"]

# --- parameters ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SynthParams:
    """The shared control parameters that fill the role templates (angles in degrees, phases
    in cycles). Control parameters, not physical numbers: the defaults are the zero-shot
    choice measured by scripts/probe_synthesis.py."""

    period_s: float = 0.5  # one gait cycle (0.6 before the stiff physics: see ref_phase)
    spine_pitch_deg: float = 45.0  # caterpillar wave amplitude on a limbless spine
    chain_modules: float = 8.0  # longer limbless chains shrink the wave as (this / n)^0.7: a
    # long chain buckles into tall arches otherwise (snake30 tips at 20-25 deg, not at 18)
    spine_lag: float = 0.2  # phase lag per spine module towards the front (cycles)
    legged_pitch_deg: float = 30.0  # spine pitch wave amplitude when the spine has limbs
    legged_modules: float = 6.0  # robots of more modules shrink that wave as (this / n)^0.7,
    # as a long chain's (its servos lift more). Chosen on the dev sample of 400 eight-module
    # trees (see deep_limb_modules): 239 moved at 30 deg, 250 at 20, 252 with this (24.4 deg
    # there), 246 with 5.0 (21.5 deg); on the five-module choice set 25 and 35 deg moved fewer
    paired_pitch_deg: float = 0.0  # the same where the module's cube has a left and a right
    # limb: a pitch wave breaks a trot's mirror symmetry (half a cycle apart) and turns it
    spine_yaw_deg: float = 15.0  # spine yaw amplitude (girdle swing / lateral wave)
    girdle_phase: float = -0.25  # spine yaw phase relative to its left limbs' step cycle
    lift_deg: float = 25.0  # limb pitch amplitude: lift (negative) and plant (positive)
    plant_deg: float = 15.0  # limb pitch offset: pushes the body up off the floor
    swing_deg: float = 25.0  # limb yaw amplitude along the heading
    swing_phase: float = -0.25  # limb yaw phase relative to its lift (stance sweeps back)
    deep_step: float = 0.5  # step cycle of a long limb's further cross-lying modules, x the
    # root's; other limbs' further modules hold still
    deep_limb_modules: float = 4.0  # a limb of at least this many modules is long. Both chosen
    # on a dev sample of 400 eight-module trees (`conro-mj atlas --modules 8 --sample 400
    # --sample-seed 100`, 2026-12-24, mujoco 4.2.0): 209 moved with only limb roots stepping;
    # limbs of 4+, deep_step 1.0: 229, 0.75: 234, 0.5: 239, 0.25: 231; limbs of 3+ at 0.5:
    # 232; every limb at 1.0: 197. No five-module tree has a limb of 4 on a spine of 2, and
    # the eight of 4 on a spine of 1 moved with it as without: the choice set cannot choose it
    limb_lag: float = 0.5  # step phase lag per spine module (0.5: trot / tripod)
    side_phase: float = 0.5  # step phase of the limbs on the far side from the reference
    # side's (antiphase)
    ref_phase: float = 0.35  # step phase of the reference side's limbs (`_reference_side`)
    # against the spine wave. Chosen on the 261 five-module trees (scripts/choose_synthesis.py,
    # 2026-12-18, mujoco 4.1.0): the former defaults (0.6 s, 0.3) moved 149; one change at a
    # time, period 0.5 s 155 and ref_phase 0.4 155 (lift, plant, swing, the pitch waves and
    # the girdle phase 132-149); from (0.5 s, 0.4): ref_phase 0.35 162, period 0.55 s 159,
    # 0.45 s 152, lift 20 deg 157, the rest 135-148. So (0.5 s, 0.35): 162 of 261 (62.1%)
    ring_pitch_deg: float = 25.0  # ring travelling-wave amplitude around -360/n
    ring_period_s: float = 0.6  # a ring's cycle (the trees' period_s was chosen without rings)
    ring_waves: float = -1.0  # waves around the ring (phase lag per link = ring_waves / n)
    ring_two_waves_modules: float = 6.0  # rings this small roll with two waves, the other
    # way round (a second mode rolls against the first's sense): measured, a six-ring's one
    # wave only rocks it (0.01 m in 20 s), two roll it 8.3-9.0 m; an eight-ring rolls 3.95 m
    # on one wave from every start and 3.3-4.8 m on two
    sidewind_modules: float = 12.0  # straight limbless chains this long or longer sidewind
    sidewind_yaw_deg: float = 25.0  # sidewinding: yaw wave amplitude
    sidewind_pitch_deg: float = 12.0  # sidewinding: pitch wave amplitude, 1/4 cycle after yaw
    sidewind_lag: float = 0.125  # sidewinding: phase lag per module along the modules' +x
    sidewind_period_s: float = 1.0  # sidewinding: one cycle

    def to_vector(self) -> np.ndarray:
        """The parameters as a float vector, in `names()` order."""
        return np.array([getattr(self, n) for n in self.names()], dtype=float)

    @classmethod
    def from_vector(cls, v) -> SynthParams:
        """Parameters from a vector in `names()` order, clipped to `bounds()`."""
        lo, hi = cls.bounds()
        v = np.clip(np.asarray(v, dtype=float), lo, hi)
        return cls(**{n: float(x) for n, x in zip(cls.names(), v, strict=True)})

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def bounds(cls) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds per parameter (for CMA-ES and from_vector)."""
        b = _BOUNDS
        return (np.array([b[n][0] for n in cls.names()], dtype=float),
                np.array([b[n][1] for n in cls.names()], dtype=float))


_BOUNDS = {
    "period_s": (0.25, 2.0),
    "spine_pitch_deg": (0.0, 85.0),
    "chain_modules": (4.0, 100.0),
    "spine_lag": (-0.5, 0.5),
    "legged_pitch_deg": (-45.0, 45.0),
    "legged_modules": (1.0, 100.0),
    "paired_pitch_deg": (-45.0, 45.0),
    "spine_yaw_deg": (-60.0, 60.0),
    "girdle_phase": (-1.0, 1.0),
    "lift_deg": (0.0, 60.0),
    "plant_deg": (-45.0, 60.0),
    "swing_deg": (-60.0, 60.0),
    "swing_phase": (-1.0, 1.0),
    "deep_step": (0.0, 1.5),
    "deep_limb_modules": (1.0, 100.0),
    "limb_lag": (-1.0, 1.0),
    "side_phase": (0.0, 1.0),
    "ref_phase": (0.0, 1.0),
    "ring_pitch_deg": (0.0, 40.0),
    "ring_period_s": (0.25, 2.0),
    "ring_waves": (-3.0, 3.0),
    "ring_two_waves_modules": (3.0, 20.0),
    "sidewind_modules": (4.0, 200.0),
    "sidewind_yaw_deg": (0.0, 60.0),
    "sidewind_pitch_deg": (0.0, 45.0),
    "sidewind_lag": (-0.5, 0.5),
    "sidewind_period_s": (0.25, 2.0),
}

# --- structure ------------------------------------------------------------------------------

# In-plane direction (deg) of each port's outward normal in the module frame (mod.PORT_GEOMETRY).
_PORT_ANGLE = {p: math.degrees(math.atan2(g.normal[1], g.normal[0]))
               for p, g in mod.PORT_GEOMETRY.items()}
# Spine score: modules on the chain less this per 90-degree turn. Chosen on the 261
# five-module trees (scripts/choose_synthesis.py with it as a parameter, 2026-12-24, mujoco
# 4.2.0): 0.5 moved 125, the former 1.5 and 2.0 162, 2.5, 3.0, 3.5, 4.0 and 6.0 168; 3.5
# inside that plateau. Held out, before the two rules below: 721 of the 1274 six-module
# trees (660 with 1.5), 519 of the sample of 1000 seven-module trees (511).
TURN_PENALTY = 3.5
# A chain-shaped robot (no module with more than two links) takes, of the best-scoring
# spines each both ways, one that leaves the modules off it furthest behind: how far their
# centroid lies ahead of the spine's, rounded to steps of this (m; a tie goes to the lead
# rule of `_choose_spine`). Chosen on the 150 chain-shaped five-module trees
# (2026-12-24, mujoco 4.2.0): the lead rule alone moved 85, the modules off the spine behind
# 101 exactly compared, 105 in steps of 0.05 m, 97 of 0.1 m; on the branched trees the same
# rule moved 75 of 111 (83 without), so it is kept to chains.
BEHIND_STEP_M = 0.05
_SIDES = ("left", "axial", "right")


@dataclass(frozen=True)
class Limb:
    """Modules hanging off one junction of the spine: root first, then breadth-first.

    A junction is a passive cube with the active ends docked into it. `port` is the port of
    that cube the limb root docks into (2, 3, 4), or 1 when the limb root owns the cube (the
    spine modules dock into it). `spine_module` is the rear spine module at the junction.
    """

    modules: tuple[int, ...]
    spine_module: int
    spine_index: int  # junction along the spine, 0 = the rear end of the rear module
    port: int
    side: str  # "left", "right" or "axial" (along the heading)


@dataclass(frozen=True)
class Structure:
    """What synthesis derives from a configuration: spine (rear to front), limbs, ring.

    `pose` is each module's planar pose with joints straight, (x, y, angle of its +x in rad),
    in the frame of the first canonical module; `forward` the heading there (unit 2-vector).
    """

    spine: tuple[int, ...]
    limbs: tuple[Limb, ...]
    ring: bool
    forward: tuple[float, float]
    pose: dict[int, tuple[float, float, float]]
    canonical: tuple[int, ...]


def _adjacency(config: Configuration) -> dict[int, dict[int, tuple[int, int]]]:
    """module -> {own port: (neighbour, neighbour's port)}."""
    adj: dict[int, dict[int, tuple[int, int]]] = {m: {} for m in config.modules}
    for c in config.connections:
        adj[c.a][c.port_a] = (c.b, c.port_b)
        adj[c.b][c.port_b] = (c.a, c.port_a)
    return adj


def _spanning_tree(adj, start: int) -> dict[int, dict[int, tuple[int, int]]]:
    """Breadth-first spanning tree from `start`, ports in order; docks (a port 1 to a passive
    port) first, other links only where docks leave a module unreached."""
    tree: dict[int, dict[int, tuple[int, int]]] = {m: {} for m in adj}
    seen = {start}
    for docks_only in (True, False):
        queue = deque(sorted(seen, key=list(adj).index))
        while queue:
            m = queue.popleft()
            for p in sorted(adj[m]):
                n, q = adj[m][p]
                if n in seen or (docks_only and (p == 1) == (q == 1)):
                    continue
                seen.add(n)
                tree[m][p] = (n, q)
                tree[n][q] = (m, p)
                queue.append(n)
    return tree


def _planar_poses(tree, start: int) -> dict[int, tuple[float, float, float]]:
    """Each module's (x, y, heading angle) with joints straight: docked faces coincide with
    opposite normals (belly-down; discovery sees no belly-up docks)."""
    pose = {start: (0.0, 0.0, 0.0)}
    queue = deque([start])
    while queue:
        m = queue.popleft()
        x, y, a = pose[m]
        for p in sorted(tree[m]):
            n, q = tree[m][p]
            if n in pose:
                continue
            an = a + math.radians(_PORT_ANGLE[p] + 180.0 - _PORT_ANGLE[q])
            fx, fy = _rotate(mod.PORT_GEOMETRY[p].center[:2], a)
            gx, gy = _rotate(mod.PORT_GEOMETRY[q].center[:2], an)
            pose[n] = (x + fx - gx, y + fy - gy, an)
            queue.append(n)
    return pose


def _rotate(v, a: float) -> tuple[float, float]:
    c, s = math.cos(a), math.sin(a)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1])


def _is_ring(adj) -> bool:
    """A single cycle through every module (each has exactly two links), of 4 or more."""
    if len(adj) < 4 or any(len(ports) != 2 for ports in adj.values()):
        return False
    start = next(iter(adj))
    seen, queue = {start}, deque([start])
    while queue:
        for n, _ in adj[queue.popleft()].values():
            if n not in seen:
                seen.add(n)
                queue.append(n)
    return len(seen) == len(adj)


@dataclass(frozen=True)
class _Junctions:
    """The robot as segments between junctions: module m runs from its passive cube
    (junction hub[m], which carries ports 2-4) to its active end (junction tip[m])."""

    hub: dict[int, int]
    tip: dict[int, int]
    at: dict[int, tuple[int, ...]]  # junction -> its modules, in tree order
    owner: dict[int, int | None]  # junction -> the module whose passive cube it is
    port: dict[int, int]  # module -> port of the junction's cube its active end docks into


def _junctions(tree, modules) -> _Junctions:
    """Glue docked faces: ports 2-4 of m are its cube, port 1 its active end."""
    parent = {}

    def slot(m, p):
        return (m, "a" if p == 1 else "p")

    def find(x):
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for m in modules:
        for p, (n, q) in tree[m].items():
            a, b = find(slot(m, p)), find(slot(n, q))
            if a != b:
                parent[max(a, b, key=str)] = min(a, b, key=str)
    ids: dict = {}
    hub, tip = {}, {}
    for m in modules:
        hub[m] = ids.setdefault(find((m, "p")), len(ids))
        tip[m] = ids.setdefault(find((m, "a")), len(ids))
    at: dict[int, list[int]] = {j: [] for j in range(len(ids))}
    owner: dict[int, int | None] = dict.fromkeys(range(len(ids)))
    for m in modules:
        at[hub[m]].append(m)
        at[tip[m]].append(m)
        owner[hub[m]] = m
    port = {m: tree[m][1][1] if 1 in tree[m] else 0 for m in modules}
    return _Junctions(hub, tip, {j: tuple(v) for j, v in at.items()}, owner, port)


def _junction_xy(pose, m: int, end: str) -> tuple[float, float]:
    """Where a module's passive cube ("hub") or active face ("tip") is, straight pose."""
    x, y, a = pose[m]
    dx = mod.PASSIVE_CENTER_X if end == "hub" else mod.HALF_LENGTH
    ox, oy = _rotate((dx, 0.0), a)
    return (x + ox, y + oy)


def _direction(pose, m: int, from_hub: bool) -> tuple[float, float]:
    a = pose[m][2] if from_hub else pose[m][2] + math.pi
    return (math.cos(a), math.sin(a))


def _best_paths(jn: _Junctions, pose) -> list[tuple[int, tuple[int, ...]]]:
    """All (start junction, modules) paths with the best spine score: modules less
    TURN_PENALTY per junction where the path does not run straight on."""
    best, paths = -math.inf, []
    for j0 in jn.at:
        stack = [(j0, (), None, 0.0)]
        while stack:
            j, path, d, score = stack.pop()
            if path:
                if score > best + 1e-9:
                    best, paths = score, []
                if abs(score - best) <= 1e-9:
                    paths.append((j0, path))
            for m in jn.at[j]:
                if path and m == path[-1]:
                    continue
                from_hub = jn.hub[m] == j
                e = _direction(pose, m, from_hub)
                turn = d is not None and e[0] * d[0] + e[1] * d[1] < 0.5
                nxt = jn.tip[m] if from_hub else jn.hub[m]
                stack.append((nxt, path + (m,), e, score + 1.0 - TURN_PENALTY * turn))
    return paths


def _path_junctions(jn: _Junctions, j0: int, path) -> list[int]:
    out = [j0]
    for m in path:
        out.append(jn.tip[m] if jn.hub[m] == out[-1] else jn.hub[m])
    return out


def _xy_of(jn: _Junctions, pose, j: int) -> tuple[float, float]:
    m = jn.at[j][0]
    return _junction_xy(pose, m, "hub" if jn.hub[m] == j else "tip")


def _forward(jn, pose, j0, path) -> tuple[float, float]:
    """Unit vector from the spine's rear junction to its front junction."""
    js = _path_junctions(jn, j0, path)
    (x0, y0), (x1, y1) = _xy_of(jn, pose, js[0]), _xy_of(jn, pose, js[-1])
    d = math.hypot(x1 - x0, y1 - y0)
    return ((x1 - x0) / d, (y1 - y0) / d)


def _choose_spine(jn, paths, pose, rank, chain: bool):
    """Of the best-scoring paths, each both ways, one rear to front. A chain-shaped robot
    first takes one that leaves the modules off it furthest behind (`BEHIND_STEP_M`), which
    may be another path of the same score. Then a limbless chain leads with its passive ends
    (measured: its caterpillar wave then goes 2.6 times as far on snake8); a spine with limbs
    leads with its active ends (the step templates were measured that way). Then the
    canonical ranks from the front."""
    limbless = any(len(path) == len(pose) for _, path in paths)
    lead = -1.0 if limbless else 1.0

    def key(item):
        j0, path = item
        fx, fy = _forward(jn, pose, j0, path)
        leading = sum(lead * _along(pose[m], (fx, fy)) > 0.5 for m in path)
        ahead_steps = round(_ahead(pose, path, (fx, fy)) / BEHIND_STEP_M) if chain else 0
        return (ahead_steps, -leading, tuple(rank[m] for m in reversed(path)))
    return min(paths, key=key)


def _ahead(pose, path, forward) -> float:
    """How far (m) the centroid of the modules off a spine lies ahead of the spine's
    centroid, along the heading (0 for a limbless spine)."""
    def centroid(ms):
        return sum(pose[m][0] * forward[0] + pose[m][1] * forward[1] for m in ms) / len(ms)
    rest = [m for m in pose if m not in path]
    return centroid(rest) - centroid(path) if rest else 0.0


def analyse(config: Configuration) -> Structure:
    """Spine, limbs, ring and heading of a configuration, by structure alone."""
    return _analyse(config, canonical_form(config).order)


def _analyse(config: Configuration, canon: tuple[int, ...]) -> Structure:
    """`analyse`, given the configuration's canonical order (ties are broken by it)."""
    if not config.modules:
        raise ValueError("an empty configuration has no structure")
    rank = {m: i for i, m in enumerate(canon)}
    adj = _adjacency(config)
    if _is_ring(adj):
        return _ring_structure(adj, canon)
    tree = _spanning_tree(adj, canon[0])
    pose = _planar_poses(tree, canon[0])
    jn = _junctions(tree, canon)
    chain = max(len(ports) for ports in adj.values()) <= 2
    j0, spine = _choose_spine(jn, _best_paths(jn, pose), pose, rank, chain)
    forward = _forward(jn, pose, j0, spine)
    limbs = _limbs(jn, pose, j0, spine, forward, rank)
    return Structure(tuple(spine), limbs, False, forward, pose, canon)


def _ring_structure(adj, canon) -> Structure:
    """A ring in link order from the first canonical module, leaving by its lowest port."""
    start = canon[0]
    order, prev, m = [start], None, start
    while True:
        nxt = [n for p, (n, _) in sorted(adj[m].items()) if n != prev]
        if not nxt or nxt[0] == start:
            break
        prev, m = m, nxt[0]
        order.append(m)
    return Structure(tuple(order), (), True, (1.0, 0.0), {}, canon)


def _limbs(jn: _Junctions, pose, j0, spine, forward, rank) -> tuple[Limb, ...]:
    """Subtrees off the spine's junctions, each with its side and place, ordered rear to
    front, then left, axial, right, then by port and canonical rank."""
    on_spine = set(spine)
    js = _path_junctions(jn, j0, spine)
    out = []
    for i, j in enumerate(js):
        rear = spine[max(0, i - 1)] if i > 0 else spine[0]
        for r in jn.at[j]:
            if r in on_spine:
                continue
            modules, queue, seen = [], deque([r]), {r}
            while queue:
                m = queue.popleft()
                modules.append(m)
                for k in (jn.hub[m], jn.tip[m]):
                    if k == j:
                        continue
                    for n in jn.at[k]:
                        if n not in seen and n not in on_spine:
                            seen.add(n)
                            queue.append(n)
            port = 1 if jn.owner[j] == r else jn.port[r]
            side = _side(_xy_of(jn, pose, j), pose[r], forward)
            out.append((Limb(tuple(modules), rear, i, port, side), rank[r]))
    out.sort(key=lambda x: (x[0].spine_index, _SIDES.index(x[0].side), x[0].port, x[1]))
    return tuple(limb for limb, _ in out)


def _side(junction_xy, root_pose, forward) -> str:
    """Left/right of the heading (cross product sign), axial when nearly along it."""
    dx, dy = root_pose[0] - junction_xy[0], root_pose[1] - junction_xy[1]
    d = math.hypot(dx, dy)
    cross = (forward[0] * dy - forward[1] * dx) / d
    if abs(cross) < 0.5:
        return "axial"
    return "left" if cross > 0 else "right"


# --- templates ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Synthesized:
    """A synthesized gait: structural role per physical module, the gait, the structure."""

    roles: dict[int, str]
    gait: Gait
    structure: Structure


def _wave(amp_deg: float, off_deg: float, phase: float) -> JointWave:
    """A joint wave kept inside the joint range (both joints share it): the offset is clipped
    and the amplitude shrunk, so the gait is a valid catalog gait for any parameters."""
    lo, hi = mod.JOINT_RANGE_DEG["pitch"]
    assert (lo, hi) == tuple(mod.JOINT_RANGE_DEG["yaw"])
    off = min(hi, max(lo, off_deg))
    room = min(hi - off, off - lo)
    amp = math.copysign(min(abs(amp_deg), room), amp_deg)
    return JointWave(math.radians(amp), math.radians(off), phase % 1.0)


_STILL = {"pitch": JointWave(), "yaw": JointWave()}


def _along(pose_m, forward) -> float:
    """Cosine between a module's +x and the heading."""
    a = pose_m[2]
    return math.cos(a) * forward[0] + math.sin(a) * forward[1]


def _sign(x: float) -> float:
    return 1.0 if x >= 0 else -1.0


def synthesize(config: Configuration, params: SynthParams | None = None) -> Synthesized:
    """A role-based gait for a configuration, from its structure alone (see the module doc).

    Every module gets a template by how it lies against the heading: along it, its pitch
    carries the travelling wave (phase lagging towards the front); across it, it steps (pitch
    lifts and plants, yaw swings, phase from its junction's place and its side). A spine
    module whose passive cube carries limbs swings them with its yaw (a girdle).

    Of a shape and its mirror image (ports 2 and 4 swapped) the one with the smaller
    canonical key is synthesized and the other gets its mirror gait (every yaw negated,
    left and right swapped), so every tie the analysis breaks is broken the same way for
    both and mirror images walk mirrored paths of the same length.
    """
    p = SynthParams() if params is None else params
    mirrored = mirror(config)
    form, mirror_form = canonical_form(config), canonical_form(mirrored)
    if mirror_form.key < form.key:
        return _mirrored(_synthesize(mirrored, mirror_form.order, p))
    return _synthesize(config, form.order, p)


def _mirror_port(port: int) -> int:
    """A port seen in the mirror: 2 and 4 swap, 1 and 3 stay."""
    return {2: 4, 4: 2}.get(port, port)


def _mirror_side(word: str) -> str:
    """A side (or a word of a role name) seen in the mirror: left and right swap."""
    return _OTHER.get(word, word)


def mirror(config: Configuration) -> Configuration:
    """The configuration's mirror image: every port 2 is a port 4 and back (the module is
    symmetric about its x-z plane, so this is the same robot seen in a mirror)."""
    connections = tuple(replace(c, port_a=_mirror_port(c.port_a), port_b=_mirror_port(c.port_b))
                        for c in config.connections)
    anchor = (None if config.anchor is None
              else (config.anchor[0], _mirror_port(config.anchor[1])))
    return replace(config, connections=connections, anchor=anchor)


def _mirrored(made: Synthesized) -> Synthesized:
    """A synthesized gait and structure seen in the mirror: yaw waves and the heading
    negated, left and right swapped, poses reflected across the first module's x axis."""
    def name(role: str) -> str:
        return "_".join(_mirror_side(x) for x in role.split("_"))

    def flip(joints: dict[str, JointWave]) -> dict[str, JointWave]:
        out = dict(joints)
        if "yaw" in out:
            w = out["yaw"]
            out["yaw"] = replace(w, amplitude=0.0 - w.amplitude, offset=0.0 - w.offset)
        return out

    g, st = made.gait, made.structure
    gait = replace(g, roles={name(r): flip(j) for r, j in g.roles.items()},
                   heading_role=name(g.heading_role), heading_deg=0.0 - g.heading_deg)
    limbs = tuple(replace(limb, side=_mirror_side(limb.side), port=_mirror_port(limb.port))
                  for limb in st.limbs)
    pose = {m: (x, 0.0 - y, 0.0 - a) for m, (x, y, a) in st.pose.items()}
    structure = replace(st, limbs=limbs, pose=pose, forward=(st.forward[0], 0.0 - st.forward[1]))
    return Synthesized({m: name(r) for m, r in made.roles.items()}, gait, structure)


def _synthesize(config: Configuration, canon: tuple[int, ...], p: SynthParams) -> Synthesized:
    """`synthesize` for one of a mirror pair, given its canonical order."""
    st = _analyse(config, canon)
    if st.ring:
        return _ring_gait(st, p)
    if _sidewinds(st, p):
        return _sidewind_gait(st, p)
    fwd = st.forward
    taper = min(1.0, (p.chain_modules / len(st.spine)) ** 0.7)
    legged_amp = p.legged_pitch_deg * min(1.0, (p.legged_modules / len(st.pose)) ** 0.7)
    pitch_amp = legged_amp if st.limbs else p.spine_pitch_deg * taper
    sided = _side_docked(st)
    girdles = _girdles(st, sided)
    paired = {i for i in sided
              if {limb.side for limb in st.limbs if limb.spine_index == i} >= {"left", "right"}}
    roles: dict[int, str] = {}
    waves: dict[str, dict[str, JointWave]] = {}
    ref = _reference_side(st)
    hand = 1.0 if ref == "right" else -1.0  # a mirror image negates every yaw

    def step(index: int, side: str) -> float:
        if side == "axial":
            return index * p.limb_lag
        return index * p.limb_lag + (p.ref_phase if side == ref else
                                     p.ref_phase + p.side_phase)

    for i, m in enumerate(st.spine):
        name = roles[m] = f"spine_{i}"
        c = _along(st.pose[m], fwd)
        if abs(c) > 0.5:
            yaw = _wave(0.0, 0.0, 0.0)
            hub_index = i if _sign(c) > 0 else i + 1  # junction of its passive cube
            if hub_index in girdles:
                yaw = _wave(hand * _sign(c) * p.spine_yaw_deg, 0.0,
                            step(hub_index, _OTHER[ref]) + p.girdle_phase)
            amp = p.paired_pitch_deg if hub_index in paired else pitch_amp
            waves[name] = {"pitch": _wave(_sign(c) * amp, 0.0, -i * p.spine_lag),
                           "yaw": yaw}
        else:
            waves[name] = _step_waves(st.pose[m], fwd, step(i, _OTHER[ref]), p)
    for k, limb in enumerate(st.limbs):
        long_limb = len(limb.modules) >= p.deep_limb_modules
        for j, m in enumerate(limb.modules):
            name = roles[m] = f"limb_{k}_{limb.side}_{j}"
            c = _along(st.pose[m], fwd)
            if abs(c) > 0.5 and j == 0:
                amp = _sign(c) * legged_amp
                waves[name] = {"pitch": _wave(amp, 0.0, -limb.spine_index * p.spine_lag),
                               "yaw": _wave(0.0, 0.0, 0.0)}
            elif j == 0 or (long_limb and abs(c) <= 0.5 and p.deep_step):
                scale = 1.0 if j == 0 else p.deep_step
                waves[name] = _step_waves(st.pose[m], fwd, step(limb.spine_index, limb.side), p,
                                          scale)
            else:
                waves[name] = dict(_STILL)
    heading_module = st.spine[len(st.spine) // 2]
    a = st.pose[heading_module][2]
    heading_deg = math.degrees(math.atan2(fwd[1], fwd[0]) - a)
    heading_deg = round((heading_deg + 180.0) % 360.0 - 180.0, 6)
    ordered = _ordered_roles(roles, st)
    gait = Gait(p.period_s, {r: waves[r] for r in ordered.values()}, roles[heading_module],
                heading_deg)
    return Synthesized(ordered, gait, st)


_OTHER = {"left": "right", "right": "left"}


def _side_docked(st: Structure) -> set[int]:
    """Spine junctions with a limb docked into a side port of the cube there."""
    return {limb.spine_index for limb in st.limbs if limb.side != "axial" and limb.port != 1}


def _girdles(st: Structure, side_docked: set[int]) -> set[int]:
    """Side-docked junctions whose cube's module swings the limbs with its yaw: all but those
    where a limb has more modules than the spine (its swing would swing the spine instead).
    Chosen on the 261 five-module trees (2026-12-24, mujoco 4.2.0): 188 moved with every
    girdle swinging, 196 with this rule, 188 where only one-module limbs swing."""
    heavy = {limb.spine_index for limb in st.limbs if len(limb.modules) > len(st.spine)}
    return side_docked - heavy


def _reference_side(st: Structure) -> str:
    """The side whose limbs step at `ref_phase` against the spine wave (the other side half a
    cycle later): the side of the rearmost limbs off the heading, or where limbs sit on both
    sides there, the side with more limb modules, else the right. So a limb's phase follows
    from where it is, not from which side it is on: keying it to "left" had made one of a
    mirror pair move and the other not in 51 of the 127 pairs of five-module trees."""
    sided = [limb for limb in st.limbs if limb.side != "axial"]
    if not sided:
        return "right"
    rear = min(limb.spine_index for limb in sided)
    at_rear = {limb.side for limb in sided if limb.spine_index == rear}
    if len(at_rear) == 1:
        return at_rear.pop()
    count = {s: sum(len(limb.modules) for limb in sided if limb.side == s) for s in _OTHER}
    if count["left"] != count["right"]:
        return max(count, key=count.get)
    return "right"


def _step_waves(pose_m, fwd, phase: float, p: SynthParams,
                scale: float = 1.0) -> dict[str, JointWave]:
    """A step cycle for a module lying across the heading: pitch plants (positive) and lifts,
    yaw sweeps the planted foot backwards. Measured: with the foot planted, +yaw moves the
    spine along the module's +y, so the swing's sign is that of y . heading."""
    a = pose_m[2]
    kappa = _sign(-math.sin(a) * fwd[0] + math.cos(a) * fwd[1])
    return {"pitch": _wave(scale * p.lift_deg, scale * p.plant_deg, phase),
            "yaw": _wave(scale * kappa * p.swing_deg, 0.0, phase + p.swing_phase)}


def _ordered_roles(roles: dict[int, str], st: Structure) -> dict[int, str]:
    """Roles in structural order: spine rear to front, then the limbs."""
    order = list(st.spine) + [m for limb in st.limbs for m in limb.modules]
    return {m: roles[m] for m in order}


def _sidewinds(st: Structure, p: SynthParams) -> bool:
    """A straight limbless chain of at least `sidewind_modules` modules (all along one line)."""
    if st.limbs or len(st.spine) < max(2, p.sidewind_modules):
        return False
    a0 = st.pose[st.spine[0]][2]
    return all(math.cos(st.pose[m][2] - a0) > 0.99 for m in st.spine)


def _sidewind_gait(st: Structure, p: SynthParams) -> Synthesized:
    """A long limbless chain sidewinds: a yaw wave and a pitch wave a quarter cycle behind it
    travel along the chain, which lifts and sets down its body in moving patches and so
    travels across its own axis, the classic gait of long modular snakes on isotropic
    friction (measured: a caterpillar wave either crawls or buckles a long chain into arches
    that tip). The phase lags along the modules' +x (their active ends), so any labelling
    of the same chain gets the same motion; the heading is the modules' +y."""
    a0 = st.pose[st.spine[0]][2]
    u = (math.cos(a0), math.sin(a0))
    along = sorted(st.spine, key=lambda m: st.pose[m][0] * u[0] + st.pose[m][1] * u[1])
    rank = {m: k for k, m in enumerate(along)}
    roles = {m: f"spine_{i}" for i, m in enumerate(st.spine)}
    waves = {roles[m]: {"yaw": _wave(p.sidewind_yaw_deg, 0.0, -rank[m] * p.sidewind_lag),
                        "pitch": _wave(p.sidewind_pitch_deg, 0.0,
                                       -rank[m] * p.sidewind_lag + 0.25)}
             for m in st.spine}
    heading_module = st.spine[len(st.spine) // 2]
    gait = Gait(p.sidewind_period_s, waves, roles[heading_module], 90.0)
    return Synthesized(_ordered_roles(roles, st), gait, st)


def _ring_gait(st: Structure, p: SynthParams) -> Synthesized:
    """A rolling ring: pitch joints bent -360/n deg to close it, a travelling wave around it
    (two, the other way round, on a ring of at most `ring_two_waves_modules`)."""
    n = len(st.spine)
    roles = {m: f"link_{k}" for k, m in enumerate(st.spine)}
    ring_waves = -2.0 * p.ring_waves if n <= p.ring_two_waves_modules else p.ring_waves
    waves = {f"link_{k}": {"pitch": _wave(p.ring_pitch_deg, -360.0 / n, -k * ring_waves / n),
                           "yaw": _wave(0.0, 0.0, 0.0)} for k in range(n)}
    gait = Gait(p.ring_period_s, waves, "link_0", 0.0, rolls=True)
    return Synthesized(roles, gait, st)
