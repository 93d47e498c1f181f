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
    gaps = _gaps(_chain(config, target, active), angles, active, target, port, standoff_m,
                 ORIENTATIONS if orientation is None else (orientation,))
    return gaps[_least_turned(gaps)]


def nearer_orientation(config: Configuration, angles: Angles, active: int, target: int,
                       port: int) -> str:
    """The dock orientation (belly-down or belly-up) the faces are nearer to now."""
    return _least_turned(_gaps(_chain(config, target, active), angles, active, target, port,
                               0.0, ORIENTATIONS))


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

    x0 = np.array([_angle(angles.get(m, (0.0, 0.0)), j) for m, j in joints])
    lo, hi = np.radians([mod.JOINT_RANGE_DEG[j] for _, j in joints]).T
    chain = _chain(config, target, active)  # once: the residual is evaluated many times
    # the orientation fixed for the solve: a smooth goal
    way = _least_turned(_gaps(chain, angles, active, target, port, 0.0, ORIENTATIONS))

    def residual(x: np.ndarray) -> np.ndarray:
        (gap,) = _gaps(chain, _with(angles, joints, x), active, target, port, standoff_m,
                       (way,)).values()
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
        return ({j: commanded[j] + v - _angle(reported[j[0]], j[1]) for j, v in want.items()},
                gap)


def _chain(config: Configuration, target: int, active: int) -> Configuration:
    """The configuration cut down to the chain of docks from `target` to `active`: its
    modules and the docks between neighbours on it (a loop elsewhere, or a dock across it,
    does not bend the chain). ValueError when no docks join them."""
    path = chain_between(config, target, active)
    if not path:
        raise ValueError(f"modules {target} and {active} are not joined by docks")
    pairs = {frozenset(p) for p in zip(path, path[1:], strict=False)}
    links, seen = [], set()
    for c in config.connections:
        pair = frozenset((c.a, c.b))
        if pair in pairs and pair not in seen:
            seen.add(pair)
            links.append(c)
    return Configuration({m: config.modules[m] for m in path}, tuple(links))


def _gaps(chain: Configuration, angles: Angles, active: int, target: int, port: int,
          standoff_m: float, ways) -> dict[str, np.ndarray]:
    """face_gap's 6-vector for each dock orientation of `ways`, the chain placed once."""
    poses, _ = geometry.module_poses(chain, angles, root=target)
    a = geometry.port_face_pose(poses[active], mod.ACTIVE_PORT, *angles.get(active, (0.0, 0.0)))
    b = geometry.port_face_pose(poses[target], port, *angles.get(target, (0.0, 0.0)))
    rel = np.linalg.inv(b) @ a
    out = {}
    for way in ways:
        # where M's face frame would be were it docked: the dock pose, face to face, then
        # backed off along M's normal
        want = np.linalg.inv(geometry.face_pose(port)) @ np.linalg.inv(geometry.dock_pose(
            mod.ACTIVE_PORT, way, port)) @ geometry.face_pose(mod.ACTIVE_PORT) @ \
            geometry.transform(None, [-standoff_m, 0.0, 0.0])
        turn = _rotvec(want[:3, :3].T @ rel[:3, :3])
        out[way] = np.concatenate([rel[:3, 3] - want[:3, 3], ANGLE_WEIGHT_M * turn])
    return out


def _least_turned(gaps: dict[str, np.ndarray]) -> str:
    """The orientation whose gap turns least (the latch takes the nearer)."""
    return min(gaps, key=lambda way: float(np.linalg.norm(gaps[way][3:])))


def _angle(joint_angles: tuple[float, float], joint: str) -> float:
    """The `joint` ("yaw" or "pitch") of a module's (yaw, pitch) report."""
    return joint_angles[mod.JOINTS.index(joint)]


def _with(angles: Angles, joints: list[Joint], x) -> Angles:
    out = dict(angles)
    for (m, j), v in zip(joints, x, strict=True):
        yaw, pitch = out.get(m, (0.0, 0.0))
        out[m] = (float(v), pitch) if j == "yaw" else (yaw, float(v))
    return out


def _rotvec(r: np.ndarray) -> np.ndarray:
    """The rotation vector (axis * angle, rad) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_rotvec()
