"""Rigid-body geometry of assembled modules, in plain numpy (no simulator).

Used to validate a plan before any model is built (overlap, loop closure), to place the
robot above the floor, and by enumeration. Poses are 4x4 homogeneous matrices. A module's
frame is its body segment's frame (see `module.py`); at zero joint angles every segment
frame equals the module frame.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from conro_mj.robot import module as mod
from conro_mj.robot.configuration import BELLY_UP, Configuration

__all__ = [
    "OVERLAP_TOLERANCE", "SEGMENT_CENTER_X", "SEGMENT_OF_PORT", "SEGMENT_SIZE", "Box", "Edge",
    "box_corners", "box_penetration", "child_pose", "coincident_free_faces", "dock_pose",
    "euler_xyz_deg", "face_pose", "find_overlap", "module_boxes", "module_poses", "planned_down",
    "port_adjacency", "port_face_pose", "port_face_world", "port_order_bfs", "resting_root",
    "rot_x", "rot_y", "rot_z", "rotation_to_quat", "transform",
]

SEGMENT_OF_PORT = {p: g.segment for p, g in mod.PORT_GEOMETRY.items()}
SEGMENT_SIZE = {"passive": mod.PASSIVE_SIZE, "body": mod.BODY_SIZE, "active": mod.ACTIVE_SIZE}
SEGMENT_CENTER_X = {
    "passive": mod.PASSIVE_CENTER_X,
    "body": mod.BODY_CENTER_X,
    "active": mod.ACTIVE_CENTER_X,
}


def transform(rotation=None, translation=None) -> np.ndarray:
    """4x4 pose from a 3x3 rotation and a translation."""
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    if translation is not None:
        t[:3, 3] = translation
    return t


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def euler_xyz_deg(euler_deg) -> np.ndarray:
    """Rotation from extrinsic x-y-z Euler angles in degrees (MuJoCo's default 'xyz')."""
    r, p, y = (math.radians(a) for a in euler_deg)
    return rot_x(r) @ rot_y(p) @ rot_z(y)


def rotation_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    q = np.array([w, x, y, z])
    return q / np.linalg.norm(q)


def face_pose(port: int) -> np.ndarray:
    """Pose of a port's face frame (x = outward normal, z = module up) in its segment."""
    return transform(mod.face_frame(port), mod.PORT_GEOMETRY[port].center)


def dock_pose(parent_port: int, orientation: str, child_port: int) -> np.ndarray:
    """Pose of the child's docking segment in the parent's docking segment.

    The faces coincide with opposite normals; belly-up turns the child 180 degrees about
    the dock axis.
    """
    turn = transform(rot_z(math.pi))
    flip = transform(rot_x(math.pi)) if orientation == BELLY_UP else np.eye(4)
    return face_pose(parent_port) @ turn @ flip @ np.linalg.inv(face_pose(child_port))


def segment_pose(segment: str, yaw: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """Pose of a segment in its module frame for given joint angles (radians).

    Yaw turns the passive connector about +z at YAW_X; pitch turns the active connector
    about +y at PITCH_X; both relative to the body.
    """
    if segment == "body":
        return np.eye(4)
    if segment == "passive":
        x, r = mod.YAW_X, rot_z(yaw)
    else:
        x, r = mod.PITCH_X, rot_y(pitch)
    return transform(None, [x, 0, 0]) @ transform(r) @ transform(None, [-x, 0, 0])


# --- Structure: root and spanning tree --------------------------------------------------


@dataclass(frozen=True)
class Edge:
    """One connection seen from module `u`: its port `port_u` to `port_v` of module `v`."""

    u: int
    port_u: int
    v: int
    port_v: int
    orientation: str


def port_adjacency(config: Configuration) -> dict[int, dict[int, Edge]]:
    """Module -> {port -> Edge}, both directions of every connection."""
    adj: dict[int, dict[int, Edge]] = {m: {} for m in config.modules}
    for c in config.connections:
        adj[c.a][c.port_a] = Edge(c.a, c.port_a, c.b, c.port_b, c.orientation)
        adj[c.b][c.port_b] = Edge(c.b, c.port_b, c.a, c.port_a, c.orientation)
    return adj


def port_order_bfs(adj: dict[int, dict[int, Edge]], root: int) -> tuple[list[int], list[Edge]]:
    """Breadth-first traversal taking ports in order 1..4; returns (visit order, tree edges).

    Ports label each neighbour, so from a fixed root this order depends only on the
    structure, never on module IDs.
    """
    seen = {root}
    order, tree = [root], []
    queue = deque([root])
    while queue:
        u = queue.popleft()
        for port in sorted(adj[u]):
            e = adj[u][port]
            if e.v not in seen:
                seen.add(e.v)
                order.append(e.v)
                tree.append(e)
                queue.append(e.v)
    return order, tree


def structural_code(adj, types: dict[int, str], root: int) -> tuple:
    """An ID-free code of the configuration seen from `root` (equal codes: same view)."""
    order, _ = port_order_bfs(adj, root)
    label = {m: i for i, m in enumerate(order)}
    edges = sorted(
        (label[e.u], e.port_u, label[e.v], e.port_v, e.orientation)
        for u in order
        for e in adj[u].values()
    )
    return tuple(types[m] for m in order), tuple(edges)


def choose_root(config: Configuration) -> int:
    """The module at the centre of the configuration, ties broken by structure, then anchor.

    Centres with the smallest structural code are one orbit of the automorphism group
    (equal codes mean an automorphism maps one onto the other), so structure cannot choose
    among them; `anchored_first` does, from where the host cable is (see there).
    """
    return anchored_first(config, port_adjacency(config), central_orbit(config))


def central_orbit(config: Configuration) -> list[int]:
    """The centres (smallest eccentricity) with the smallest structural code: one module for
    a tree, one orbit of equivalent modules for a symmetric configuration (all of a ring)."""
    adj = port_adjacency(config)
    ecc = {}
    for m in config.modules:
        order, _ = port_order_bfs(adj, m)
        depth = {m: 0}
        for u in order:
            for e in adj[u].values():
                depth.setdefault(e.v, depth[u] + 1)
        ecc[m] = max(depth.values())
    best = min(ecc.values())
    centres = [m for m in config.modules if ecc[m] == best]
    codes = {m: structural_code(adj, config.modules, m) for m in centres}
    low = min(codes.values())
    return [m for m in centres if codes[m] == low]


def resting_root(config: Configuration, joints, turn: np.ndarray) -> tuple[int, np.ndarray]:
    """The body-tree root for a build, and its world pose: of the central orbit, the module
    lowest in the planned pose (the plan posed from `choose_root`, turned by `turn`).

    Which of a ring's equivalent modules roots the tree decides where the soft loop-closing
    weld sits; taking the lowest puts it at the same place relative to the floor whichever
    module rests there. Heights equal to the micrometre tie (a flat ring); the anchor's
    traversal decides (as in `anchored_first`). A tree has one central module: it is the
    root, posed at `turn`.
    """
    adj = port_adjacency(config)
    tied = central_orbit(config)
    first = anchored_first(config, adj, tied)
    if len(tied) == 1:
        return first, turn
    poses, _ = module_poses(config, joints, first, turn)
    rank = {m: i for i, m in enumerate(port_order_bfs(adj, first)[0])}
    low = min(tied, key=lambda m: (round(float(poses[m][2, 3]), 6), rank[m]))
    return low, poses[low]


def anchored_first(config: Configuration, adj, tied: list[int]) -> int:
    """The first of `tied` (one orbit) in the port-ordered traversal from the anchor module.

    That traversal depends only on structure and on where the host cable is, so the same
    physical robot gets the same root whatever its IDs. Without an anchor (a plan with no
    host) the first of `tied` in the configuration's order is taken: all of them give the
    same model up to module names, so the simulation does not depend on the choice.
    """
    if len(tied) == 1:
        return tied[0]
    tied_set = set(tied)
    if config.anchor is not None and config.anchor[0] in adj:
        order, _ = port_order_bfs(adj, config.anchor[0])
    else:
        order = []
    return next(m for m in [*order, *config.order] if m in tied_set)


# --- Module poses and boxes -------------------------------------------------------------


def module_poses(
    config: Configuration,
    joints: dict[int, tuple[float, float]] | None = None,
    root: int | None = None,
    root_pose: np.ndarray | None = None,
) -> tuple[dict[int, np.ndarray], list[tuple[Edge, float, float]]]:
    """World poses of all modules along a spanning tree, and the loop-closure errors.

    `joints` gives (yaw, pitch) in radians per module (default straight). Returns
    (module id -> pose, [(non-tree edge, position error m, angle error rad)]).
    """
    joints = joints or {}
    adj = port_adjacency(config)
    root = choose_root(config) if root is None else root
    poses = {root: np.eye(4) if root_pose is None else root_pose}
    order, tree = port_order_bfs(adj, root)
    tree_set = set()
    for e in tree:
        poses[e.v] = child_pose(poses[e.u], e, joints)
        tree_set.add((e.u, e.port_u))
        tree_set.add((e.v, e.port_v))
    errors = []
    for c in config.connections:
        if (c.a, c.port_a) in tree_set:
            continue
        e = Edge(c.a, c.port_a, c.b, c.port_b, c.orientation)
        predicted = child_pose(poses[e.u], e, joints)
        actual = poses[e.v]
        dpos = float(np.linalg.norm(predicted[:3, 3] - actual[:3, 3]))
        rel = predicted[:3, :3].T @ actual[:3, :3]
        dang = math.acos(max(-1.0, min(1.0, (np.trace(rel) - 1) / 2)))
        errors.append((e, dpos, dang))
    return poses, errors


def planned_down(config: Configuration, joints: dict[int, tuple[float, float]] | None = None,
                 euler_deg=(0.0, 0.0, 0.0)) -> dict[int, tuple[float, float, float]]:
    """Gravity's unit direction in each module's frame with the plan built as planned (root
    turned by `euler_deg`): what tilt sensors read in the pose a catalog gait assumes."""
    turn = transform(euler_xyz_deg(euler_deg))
    poses, _ = module_poses(config, joints, root_pose=turn)
    return {m: tuple(float(x) for x in -pose[2, :3]) for m, pose in poses.items()}


def child_pose(parent_pose: np.ndarray, e: Edge, joints) -> np.ndarray:
    """World pose of module e.v docked through port e.port_u of module e.u at `parent_pose`."""
    pu = joints.get(e.u, (0.0, 0.0))
    pv = joints.get(e.v, (0.0, 0.0))
    seg_u = segment_pose(SEGMENT_OF_PORT[e.port_u], *pu)
    seg_v = segment_pose(SEGMENT_OF_PORT[e.port_v], *pv)
    return parent_pose @ seg_u @ dock_pose(e.port_u, e.orientation, e.port_v) @ np.linalg.inv(
        seg_v
    )


@dataclass(frozen=True)
class Box:
    """An oriented box: centre, rotation (columns = axes) and half extents."""

    center: np.ndarray
    rotation: np.ndarray
    half: np.ndarray


_CORNER_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


def box_corners(center: np.ndarray, rotation: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The 8 corners (8 x 3) of an oriented box."""
    return center + (_CORNER_SIGNS * half) @ rotation.T


def module_boxes(pose: np.ndarray, yaw: float = 0.0, pitch: float = 0.0) -> dict[str, Box]:
    """The three collision boxes of a module at `pose` with the given joint angles."""
    boxes = {}
    for seg in mod.SEGMENTS:
        t = pose @ segment_pose(seg, yaw, pitch)
        c = t[:3, :3] @ np.array([SEGMENT_CENTER_X[seg], 0, 0]) + t[:3, 3]
        boxes[seg] = Box(c, t[:3, :3], np.array(SEGMENT_SIZE[seg]) / 2)
    return boxes


def box_penetration(a: Box, b: Box) -> float:
    """Smallest overlap along the 15 separating axes (the boxes' own axes and their cross
    products); <= 0 means the boxes are apart."""
    ra_axes, rb_axes = a.rotation.T, b.rotation.T  # rows: each box's axes
    u, v = ra_axes[:, None, :], rb_axes[None, :, :]  # every pair (np.cross is slow here)
    cross = np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                      u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                      u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)
    axes = np.concatenate([ra_axes, rb_axes, cross.reshape(9, 3)])
    n = np.linalg.norm(axes, axis=1)
    axes = axes[n > 1e-9] / n[n > 1e-9, None]  # parallel edges give no axis
    ra = np.abs(axes @ a.rotation) @ a.half
    rb = np.abs(axes @ b.rotation) @ b.half
    return float(np.min(ra + rb - np.abs(axes @ (b.center - a.center))))


OVERLAP_TOLERANCE = 0.0005  # m: touching docked faces are not an overlap


def find_overlap(
    config: Configuration,
    joints: dict[int, tuple[float, float]] | None = None,
    poses: dict[int, np.ndarray] | None = None,
) -> tuple[int, int] | None:
    """The first pair of modules (sorted ids) whose boxes overlap, or None.

    Faces of docked segments touch by construction; only penetration deeper than
    OVERLAP_TOLERANCE counts.
    """
    joints = joints or {}
    if poses is None:
        poses, _ = module_poses(config, joints)
    ids = sorted(poses)
    boxes = {m: module_boxes(poses[m], *joints.get(m, (0.0, 0.0))) for m in ids}
    centres = np.array([poses[m][:3, 3] for m in ids])
    reach = mod.LENGTH * 1.2
    for i, a in enumerate(ids):
        near = np.nonzero(np.linalg.norm(centres[i + 1 :] - centres[i], axis=1) < reach)[0]
        for j in near:
            b = ids[i + 1 + j]
            for ba in boxes[a].values():
                for bb in boxes[b].values():
                    if box_penetration(ba, bb) > OVERLAP_TOLERANCE:
                        return a, b
    return None


FACE_MATCH_TOLERANCE = 0.001  # m: faces this close, normals opposite, meet like a dock


def port_face_pose(pose: np.ndarray, port: int, yaw: float = 0.0, pitch: float = 0.0
                   ) -> np.ndarray:
    """The world pose (4x4) of a port's face frame of a module at `pose` (its body segment's)
    with these joint angles (rad)."""
    return pose @ segment_pose(SEGMENT_OF_PORT[port], yaw, pitch) @ face_pose(port)


def port_face_world(pose: np.ndarray, port: int, yaw: float = 0.0, pitch: float = 0.0):
    """World (centre, outward normal, up) of a port face of a module at `pose`."""
    t = port_face_pose(pose, port, yaw, pitch)
    return t[:3, 3], t[:3, 0], t[:3, 2]


def coincident_free_faces(
    config: Configuration,
    joints: dict[int, tuple[float, float]] | None = None,
    poses: dict[int, np.ndarray] | None = None,
) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Pairs of free ports of different modules whose faces meet as if docked.

    The plan does not dock them, but nothing tells an aligned face from a latched one
    (an IR pair would link across them), so callers may want to know.
    """
    joints = joints or {}
    if poses is None:
        poses, _ = module_poses(config, joints)
    used = {(c.a, c.port_a) for c in config.connections} | {
        (c.b, c.port_b) for c in config.connections
    }
    faces = [
        ((m, p), *port_face_world(poses[m], p, *joints.get(m, (0.0, 0.0))))
        for m in sorted(poses)
        for p in mod.PORTS
        if (m, p) not in used
    ]
    out = []
    for i, (a, ca, na, _) in enumerate(faces):
        for b, cb, nb, _ in faces[i + 1 :]:
            if a[0] != b[0] and np.linalg.norm(ca - cb) < FACE_MATCH_TOLERANCE and na @ nb < -0.999:
                out.append((a, b))
    return out
