"""Gait synthesis from a configuration's structure alone (role-based control, Stoy/Shen/Will).

`analyse` reads a Configuration (what discovery found, never a plan) and derives a spine, the
limbs hanging off it with their side and place along the spine, and a forward heading, by
structure alone (ties broken by the canonical order). `synthesize` fills role templates with a
small shared parameter vector (`SynthParams`): spine modules carry a travelling wave whose phase
lags along the spine, limbs a step cycle (lift/plant with the pitch joint, swing with the yaw
joint) whose phase follows their place on the spine and their side, and a ring rolls with a
travelling wave of its pitch joints.

Physics used (all modules belly-down, joints straight, so every module lies flat): a module's
pitch axis is horizontal (+y), its yaw axis vertical. Positive pitch turns a module's active
connector down relative to its body (about +y), so for a limb docked beside the spine a
positive pitch plants the limb and lifts the body. The yaw joint at a limb's hub, with the foot
planted, moves the spine along -y of the limb per radian; that sets each limb's swing sign.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

import numpy as np

from conro_mj import module as mod
from conro_mj.configuration import Configuration
from conro_mj.gait import Gait, JointWave
from conro_mj.identification import canonical_form

# --- parameters ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SynthParams:
    """The shared control parameters that fill the role templates (angles in degrees, phases
    in cycles). Control parameters, not physical numbers: the defaults are the zero-shot
    choice measured by scripts/probe_synthesis.py."""

    period_s: float = 0.6  # one gait cycle
    spine_pitch_deg: float = 45.0  # caterpillar wave amplitude on a limbless spine
    spine_lag: float = 0.2  # phase lag per spine module towards the front (cycles)
    legged_pitch_deg: float = 30.0  # spine pitch wave amplitude when the spine has limbs
    spine_yaw_deg: float = 15.0  # spine yaw amplitude (girdle swing / lateral wave)
    girdle_phase: float = -0.25  # spine yaw phase relative to its left limbs' step cycle
    lift_deg: float = 25.0  # limb pitch amplitude: lift (negative) and plant (positive)
    plant_deg: float = 15.0  # limb pitch offset: pushes the body up off the floor
    swing_deg: float = 25.0  # limb yaw amplitude along the heading
    swing_phase: float = -0.25  # limb yaw phase relative to its lift (stance sweeps back)
    limb_lag: float = 0.5  # step phase lag per spine module (0.5: trot / tripod)
    side_phase: float = 0.5  # right limbs' step phase relative to left ones (antiphase)
    ring_pitch_deg: float = 25.0  # ring travelling-wave amplitude around -360/n
    ring_waves: float = -1.0  # waves around the ring (phase lag per link = ring_waves / n)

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
    "spine_lag": (-0.5, 0.5),
    "legged_pitch_deg": (-45.0, 45.0),
    "spine_yaw_deg": (-60.0, 60.0),
    "girdle_phase": (-1.0, 1.0),
    "lift_deg": (0.0, 60.0),
    "plant_deg": (-45.0, 60.0),
    "swing_deg": (-60.0, 60.0),
    "swing_phase": (-1.0, 1.0),
    "limb_lag": (-1.0, 1.0),
    "side_phase": (0.0, 1.0),
    "ring_pitch_deg": (0.0, 40.0),
    "ring_waves": (-3.0, 3.0),
}

# --- structure ------------------------------------------------------------------------------

# In-plane direction (deg) of each port's outward normal in the module frame (mod.PORT_GEOMETRY).
_PORT_ANGLE = {p: math.degrees(math.atan2(g.normal[1], g.normal[0]))
               for p, g in mod.PORT_GEOMETRY.items()}
TURN_PENALTY = 1.5  # spine score: modules on the chain less this per 90-degree turn


@dataclass(frozen=True)
class Limb:
    """Modules hanging off one spine module: root first (breadth-first in port order)."""

    modules: tuple[int, ...]
    spine_module: int
    spine_index: int  # place along the spine, 0 = rear
    port: int  # the spine module's port the limb hangs on (1..4)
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
    """Breadth-first spanning tree from `start`, ports in order (drops loop-closing links)."""
    tree: dict[int, dict[int, tuple[int, int]]] = {m: {} for m in adj}
    seen, queue = {start}, deque([start])
    while queue:
        m = queue.popleft()
        for p in sorted(adj[m]):
            n, q = adj[m][p]
            if n not in seen:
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


def _parallel(a: float, b: float) -> bool:
    return abs(math.cos(a - b)) > 0.5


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


def _best_paths(tree, pose) -> list[list[int]]:
    """All paths of the tree with the best spine score (modules - TURN_PENALTY x turns)."""
    best, paths = -math.inf, []
    for s in tree:
        # depth-first from s, scoring the path s .. m
        stack = [(s, None, 1.0, [s])]
        while stack:
            m, prev, score, path = stack.pop()
            if score > best + 1e-9:
                best, paths = score, [path]
            elif abs(score - best) <= 1e-9:
                paths.append(path)
            for n, _ in tree[m].values():
                if n == prev:
                    continue
                turn = not _parallel(pose[m][2], pose[n][2])
                stack.append((n, m, score + 1.0 - TURN_PENALTY * turn, path + [n]))
    return paths


def _forward(path: list[int], pose) -> tuple[float, float]:
    """Unit vector from the path's first module to its last (or the module's +x alone)."""
    if len(path) == 1:
        a = pose[path[0]][2]
        return (math.cos(a), math.sin(a))
    (x0, y0, _), (x1, y1, _) = pose[path[0]], pose[path[-1]]
    d = math.hypot(x1 - x0, y1 - y0)
    return ((x1 - x0) / d, (y1 - y0) / d)


def _choose_spine(paths, pose, rank) -> list[int]:
    """The best path, rear to front: most modules pointing forward (active end leading, like a
    caterpillar's head), then the canonical ranks from the front."""
    def key(path):
        fx, fy = _forward(path, pose)
        ahead = sum(math.cos(pose[m][2]) * fx + math.sin(pose[m][2]) * fy > 0.5 for m in path)
        return (-ahead, tuple(rank[m] for m in reversed(path)))
    return min(paths, key=key)


def analyse(config: Configuration) -> Structure:
    """Spine, limbs, ring and heading of a configuration, by structure alone."""
    if not config.modules:
        raise ValueError("an empty configuration has no structure")
    canon = canonical_form(config).order
    rank = {m: i for i, m in enumerate(canon)}
    adj = _adjacency(config)
    if _is_ring(adj):
        return _ring_structure(adj, canon)
    tree = _spanning_tree(adj, canon[0])
    pose = _planar_poses(tree, canon[0])
    candidates = [p for p in _best_paths(tree, pose)] + [list(reversed(p))
                                                          for p in _best_paths(tree, pose)]
    spine = _choose_spine(candidates, pose, rank)
    forward = _forward(spine, pose)
    limbs = _limbs(tree, pose, spine, forward)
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


def _limbs(tree, pose, spine, forward) -> tuple[Limb, ...]:
    """Subtrees off the spine, each with its side and place, ordered rear to front, then
    left before right, then by port."""
    on_spine = set(spine)
    out = []
    for i, s in enumerate(spine):
        for p in sorted(tree[s]):
            r, _ = tree[s][p]
            if r in on_spine:
                continue
            modules, queue, seen = [], deque([r]), {s, r}
            while queue:
                m = queue.popleft()
                modules.append(m)
                for q in sorted(tree[m]):
                    n, _ = tree[m][q]
                    if n not in seen:
                        seen.add(n)
                        queue.append(n)
            out.append(Limb(tuple(modules), s, i, p, _side(pose[s], pose[r], forward)))
    order = {"left": 0, "axial": 1, "right": 2}
    return tuple(sorted(out, key=lambda limb: (limb.spine_index, order[limb.side], limb.port)))


def _side(spine_pose, root_pose, forward) -> str:
    """Left/right of the heading (cross product sign), axial when nearly along it."""
    dx, dy = root_pose[0] - spine_pose[0], root_pose[1] - spine_pose[1]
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
    return JointWave(math.radians(amp_deg), math.radians(off_deg), phase % 1.0)


def _along(pose_m, forward) -> float:
    """Cosine between a module's +x and the heading."""
    a = pose_m[2]
    return math.cos(a) * forward[0] + math.sin(a) * forward[1]


def _sign(x: float) -> float:
    return 1.0 if x >= 0 else -1.0


def synthesize(config: Configuration, params: SynthParams | None = None) -> Synthesized:
    """A role-based gait for a configuration, from its structure alone (see the module doc)."""
    p = SynthParams() if params is None else params
    st = analyse(config)
    if st.ring:
        return _ring_gait(st, p)
    roles: dict[int, str] = {}
    waves: dict[str, dict[str, JointWave]] = {}
    fwd = st.forward
    has_limbs = bool(st.limbs)
    step = {}  # spine index -> left limbs' step phase there
    for i in range(len(st.spine)):
        step[i] = i * p.limb_lag
    for i, m in enumerate(st.spine):
        name = f"spine_{i}"
        roles[m] = name
        sigma = _sign(_along(st.pose[m], fwd))
        parallel = abs(_along(st.pose[m], fwd)) > 0.5
        pitch_amp = (p.legged_pitch_deg if has_limbs else p.spine_pitch_deg) * sigma
        if not parallel:
            pitch_amp = 0.0
        wave_phase = -i * p.spine_lag
        if has_limbs:
            yaw = _wave(sigma * p.spine_yaw_deg, 0.0, step[i] + p.girdle_phase)
        else:
            yaw = _wave(0.0, 0.0, 0.0)
        waves[name] = {"pitch": _wave(pitch_amp, 0.0, wave_phase), "yaw": yaw}
    for k, limb in enumerate(st.limbs):
        phase = step[limb.spine_index] + (p.side_phase if limb.side == "right" else 0.0)
        for j, m in enumerate(limb.modules):
            name = f"limb_{k}_{limb.side}_{j}"
            roles[m] = name
            if j > 0:
                waves[name] = {"pitch": _wave(0.0, 0.0, 0.0), "yaw": _wave(0.0, 0.0, 0.0)}
                continue
            a = st.pose[m][2]
            if limb.side == "axial":
                sigma = _sign(_along(st.pose[m], fwd))
                i = limb.spine_index
                waves[name] = {"pitch": _wave(sigma * p.legged_pitch_deg, 0.0, -i * p.spine_lag),
                               "yaw": _wave(0.0, 0.0, 0.0)}
                continue
            # measured: with the foot planted, +yaw moves the spine along +y of the limb
            y_dot_f = -math.sin(a) * fwd[0] + math.cos(a) * fwd[1]
            kappa = _sign(y_dot_f)
            waves[name] = {"pitch": _wave(p.lift_deg, p.plant_deg, phase),
                           "yaw": _wave(kappa * p.swing_deg, 0.0, phase + p.swing_phase)}
    heading_module = st.spine[len(st.spine) // 2]
    a = st.pose[heading_module][2]
    heading_deg = math.degrees(math.atan2(fwd[1], fwd[0]) - a)
    heading_deg = (heading_deg + 180.0) % 360.0 - 180.0
    gait = Gait(p.period_s, _ordered(waves, roles), roles[heading_module], round(heading_deg, 6))
    return Synthesized(_ordered_roles(roles, st), gait, st)


def _ordered(waves, roles) -> dict[str, dict[str, JointWave]]:
    return {roles[m]: waves[roles[m]] for m in roles}


def _ordered_roles(roles: dict[int, str], st: Structure) -> dict[int, str]:
    """Roles in structural order: spine rear to front, then the limbs."""
    order = list(st.spine) + [m for limb in st.limbs for m in limb.modules]
    return {m: roles[m] for m in order}


def _ring_gait(st: Structure, p: SynthParams) -> Synthesized:
    """A rolling ring: pitch joints bent -360/n deg to close it, a travelling wave around it."""
    n = len(st.spine)
    roles = {m: f"link_{k}" for k, m in enumerate(st.spine)}
    waves = {f"link_{k}": {"pitch": _wave(p.ring_pitch_deg, -360.0 / n, -k * p.ring_waves / n),
                           "yaw": _wave(0.0, 0.0, 0.0)} for k in range(n)}
    gait = Gait(p.period_s, waves, "link_0", 180.0, rolls=True)
    return Synthesized(roles, gait, st)


__all__ = ["Limb", "Structure", "SynthParams", "Synthesized", "analyse", "synthesize"]
