"""Aiming a dock by the robot's own kinematics: joint targets that bring module M's active
face onto port p of module T, from the discovered structure and the joints' reported angles.

The host knows how its modules are docked (discovery) and every joint's angle (the servo
potentiometers' reports); with the module's dimensions that gives where M's face is relative
to T's, whatever the robot's pose on the floor. Solving for the approach joints that close
that gap (scipy's least squares over the joints' ranges) aims the face; re-reading the angles
and correcting the targets by what the servos missed (they sag under load) tightens it.
The IR search (docking.dock) does the rest: the latch needs the IR link and the tolerance,
which only the faces themselves can tell.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from conro_mj.robot import geometry
from conro_mj.robot import module as mod
from conro_mj.robot.configuration import ORIENTATIONS, Configuration

__all__ = ["ANGLE_WEIGHT_M", "Aim", "chain_between", "face_gap", "nearer_orientation", "solve"]

Joint = tuple[int, str]  # (module id, "yaw" | "pitch")
Angles = dict[int, tuple[float, float]]  # module -> (yaw, pitch) rad, as reported

# Control choices: a radian of turn counts as much as this many metres of offset (the
# latch's 5 deg angle tolerance weighs like its 3 mm centre tolerance).
ANGLE_WEIGHT_M = mod.LATCH_CENTRE_TOL / math.radians(mod.LATCH_ANGLE_TOL_DEG)
STAY_WEIGHT_M = 1e-3  # per rad moved: of the joint sets that close the gap, the nearest


def face_gap(config: Configuration, angles: Angles, active: int, target: int, port: int,
             standoff_m: float = 0.0, orientation: str | None = None) -> np.ndarray:
    """The 6-vector from where `active`'s port-1 face is to where docking into (`target`,
    `port`) in `orientation` would put it (None: belly-down or belly-up, the nearer, as the
    latch takes either), `standoff_m` out along the target face's normal: the offset (m) and
    the turn (rotation vector, rad, times ANGLE_WEIGHT_M), in the target face's frame. Zero
    when the faces meet as a latch closes them. The faces are placed along the chain of docks
    between them (`chain_between`), so only those modules' angles are needed."""
    path = chain_between(config, target, active)
    if not path:
        raise ValueError(f"modules {target} and {active} are not joined by docks")
    poses, _ = geometry.module_poses(_chain_config(config, path), angles, root=target)
    a = _face(poses[active], mod.ACTIVE_PORT, angles.get(active, (0.0, 0.0)))
    b = _face(poses[target], port, angles.get(target, (0.0, 0.0)))
    rel = np.linalg.inv(b) @ a
    gaps = []
    for way in ORIENTATIONS if orientation is None else (orientation,):
        # where M's face frame would be were it docked: the dock pose, face to face, then
        # backed off along M's normal
        want = np.linalg.inv(geometry.face_pose(port)) @ np.linalg.inv(geometry.dock_pose(
            mod.ACTIVE_PORT, way, port)) @ geometry.face_pose(mod.ACTIVE_PORT) @ \
            geometry.transform(None, [-standoff_m, 0.0, 0.0])
        turn = _rotvec(want[:3, :3].T @ rel[:3, :3])
        gaps.append(np.concatenate([rel[:3, 3] - want[:3, 3], ANGLE_WEIGHT_M * turn]))
    return min(gaps, key=lambda g: float(np.linalg.norm(g[3:])))


def nearer_orientation(config: Configuration, angles: Angles, active: int, target: int,
                       port: int) -> str:
    """The dock orientation (belly-down or belly-up) the faces are nearer to now."""
    turns = {way: float(np.linalg.norm(face_gap(config, angles, active, target, port, 0.0,
                                                way)[3:])) for way in ORIENTATIONS}
    return min(ORIENTATIONS, key=turns.__getitem__)


def chain_between(config: Configuration, start: int, end: int) -> list[int]:
    """The modules on a shortest chain of docks from `start` to `end`, both included; []
    when none joins them."""
    import networkx as nx

    from conro_mj.topology.graphs import connectivity_graph

    try:
        return nx.shortest_path(connectivity_graph(config), start, end)
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return []


def solve(config: Configuration, angles: Angles, joints: list[Joint], active: int, target: int,
          port: int, standoff_m: float = 0.0) -> tuple[dict[Joint, float], float]:
    """The angles of `joints` (the others as reported) that bring the faces to `standoff_m`
    of each other, aligned: ({joint: rad}, the weighted gap left, m). From the reported
    angles, within each joint's range."""
    from scipy.optimize import least_squares

    index = {"yaw": 0, "pitch": 1}
    x0 = np.array([angles.get(m, (0.0, 0.0))[index[j]] for m, j in joints])
    lo, hi = np.radians([mod.JOINT_RANGE_DEG[j] for _, j in joints]).T
    way = nearer_orientation(config, angles, active, target, port)  # fixed: a smooth goal

    def residual(x: np.ndarray) -> np.ndarray:
        gap = face_gap(config, _with(angles, joints, x), active, target, port, standoff_m,
                       way)
        return np.concatenate([gap, STAY_WEIGHT_M * (x - x0)])

    fit = least_squares(residual, np.clip(x0, lo, hi), bounds=(lo, hi), x_scale=0.1)
    return ({j: float(v) for j, v in zip(joints, fit.x, strict=True)},
            float(np.linalg.norm(fit.fun[:6])))


@dataclass(frozen=True)
class Aim:
    """What the approach needs to aim M's face at (T, port): the host's configuration (its
    discovered structure), the joints it may move and where it reads the joints' angles
    (the modules' reports)."""

    config: Configuration
    active: int
    target: int
    port: int
    joints: tuple[Joint, ...]
    angles: Callable[[], Angles]

    def targets(self, commanded: dict[Joint, float], standoff_m: float
                ) -> tuple[dict[Joint, float], float]:
        """Servo targets for `joints` that bring the face to `standoff_m`: the solved angles
        plus what each servo now misses of its `commanded` target (held short by its load
        and the floor's friction); and the gap the solution leaves (m, weighted). No targets
        (and an infinite gap) when no docks join T to M or a module between them or of
        `joints` did not report."""
        reported = self.angles()
        path = chain_between(self.config, self.target, self.active)
        if not path or any(m not in reported for m in {*path, *(m for m, _ in self.joints)}):
            return {}, math.inf  # not joined, or a module fell silent: nothing to aim by
        want, gap = solve(self.config, reported, list(self.joints), self.active, self.target,
                          self.port, standoff_m)
        index = {"yaw": 0, "pitch": 1}
        return ({j: commanded[j] + v - reported[j[0]][index[j[1]]] for j, v in want.items()},
                gap)


def _chain_config(config: Configuration, path: list[int]) -> Configuration:
    """The configuration cut down to the chain `path`: its modules and the docks between
    neighbours on it (a loop elsewhere, or a dock across it, does not bend the chain)."""
    pairs = {frozenset(p) for p in zip(path, path[1:], strict=False)}
    links, seen = [], set()
    for c in config.connections:
        pair = frozenset((c.a, c.b))
        if pair in pairs and pair not in seen:
            seen.add(pair)
            links.append(c)
    return Configuration({m: config.modules[m] for m in path}, tuple(links))


def _with(angles: Angles, joints: list[Joint], x) -> Angles:
    out = dict(angles)
    for (m, j), v in zip(joints, x, strict=True):
        yaw, pitch = out.get(m, (0.0, 0.0))
        out[m] = (float(v), pitch) if j == "yaw" else (yaw, float(v))
    return out


def _face(pose: np.ndarray, port: int, joint: tuple[float, float]) -> np.ndarray:
    return pose @ geometry.segment_pose(geometry.SEGMENT_OF_PORT[port], *joint) @ \
        geometry.face_pose(port)


def _rotvec(r: np.ndarray) -> np.ndarray:
    """The rotation vector (axis * angle, rad) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_rotvec()
