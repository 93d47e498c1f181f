"""Locating a module that is not on the robot, from IR strengths alone.

A free module lying belly-down on the floor has three unknowns in the plane (x, y, heading).
Each reading of one receiver, taken at a receiver pose the robot knows from its kinematics,
is the sum of what the module's four emitters send it (`ir.strength_model`, the receiver's
datasheet). Fitting that model to a scan of readings finds the module: a grid over the
plane and the heading, then least squares from the best cells. The module's four faces
look alike to one receiver (an emitter beside the centre of a face), so which face is seen
stays open; where that face is and which way it points does not (`facing_face`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from conro_mj.physics.ir import strength_model
from conro_mj.robot import geometry
from conro_mj.robot import module as mod

__all__ = ["Fix", "facing_face", "fit", "module_pose", "predict", "receivers"]

_EMITTERS = np.array([mod.ir_sites(p)[0] for p in mod.PORTS])  # module frame, joints straight
_NORMALS = np.array([geometry.face_pose(p)[:3, 0] for p in mod.PORTS])
_EPS = mod.IR_SENSE_FLOOR / 2  # log(s + eps): a zero reading still says "not this close"
_BATCH = 4000  # candidate poses scored per NumPy call (memory, not accuracy)


@dataclass(frozen=True)
class Fix:
    """A located module: its planar pose (x m, y m, heading rad) in the frame of the
    receiver poses, and the fit's cost (half the sum of squared log errors)."""

    x: float
    y: float
    heading: float
    cost: float

    @property
    def pose(self) -> np.ndarray:
        return module_pose(self.x, self.y, self.heading)


def module_pose(x: float, y: float, heading: float) -> np.ndarray:
    """The 4x4 pose of a module lying belly-down at (x, y) turned `heading` about z, in a
    level frame whose origin is at the height of a module's centre (one lying on the floor)."""
    return geometry.transform(geometry.rot_z(heading), [x, y, 0.0])


def receivers(faces) -> tuple[np.ndarray, np.ndarray]:
    """Receiver positions and normals, (k, 3) each, of the given face frames (4x4 each):
    a face's receiver sits IR_OFFSET to the right of its centre (module.ir_sites)."""
    f = np.asarray(faces, dtype=float).reshape(-1, 4, 4)
    return f[:, :3, 3] - mod.IR_OFFSET * f[:, :3, 1], f[:, :3, 0]


def predict(poses: np.ndarray, at: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Summed strengths (c, k): module c of `poses` (c, 3: x, y, heading) heard by the
    receivers at `at` with `normals` (k, 3 each). Occlusion is not modelled: a face turned
    away is outside the cones anyway."""
    poses = np.atleast_2d(poses)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    zero, one = np.zeros_like(c), np.ones_like(c)
    rot = np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1),
                    np.stack([zero, zero, one], -1)], -2)
    shift = np.stack([poses[:, 0], poses[:, 1], zero], -1)
    emit = np.einsum("cij,ej->cei", rot, _EMITTERS) + shift[:, None]
    normal = np.einsum("cij,ej->cei", rot, _NORMALS)
    v = at[None, None] - emit[:, :, None]  # (c, emitter, receiver, 3)
    dist = np.linalg.norm(v, axis=-1)
    u = v / np.maximum(dist, 1e-9)[..., None]
    cos_e = np.einsum("cei,ceki->cek", normal, u)
    cos_r = -np.einsum("ki,ceki->cek", normals, u)
    return strength_model(dist, cos_e, cos_r).sum(axis=1)


def fit(faces, readings, centre, span_m: float, step_m: float, heading_step_deg: float = 15.0,
        prior: float | None = None, prior_sd: float = math.radians(3.0), starts: int = 8) -> Fix:
    """The module pose that best explains `readings` taken at receiver `faces`, searched
    within `span_m` of `centre` (x, y) on a `step_m` grid and over every heading, then
    refined. `prior` (rad, with `prior_sd`) pulls the heading towards an earlier fix: close
    to a face the readings tell its position well and its angle poorly."""
    from scipy.optimize import least_squares

    at, normals = receivers(faces)
    want = np.log(np.asarray(readings, dtype=float) + _EPS)
    if len(want) != len(at):
        raise ValueError(f"{len(want)} readings for {len(at)} receiver poses")
    grid = np.arange(-span_m, span_m + step_m / 2, step_m)
    headings = np.radians(np.arange(0.0, 360.0, heading_step_deg))
    gx, gy, gh = np.meshgrid(centre[0] + grid, centre[1] + grid, headings, indexing="ij")
    cells = np.stack([gx.ravel(), gy.ravel(), gh.ravel()], -1)

    def turn(h):
        return (h - prior + math.pi) % (2 * math.pi) - math.pi

    cost = np.concatenate([
        ((np.log(predict(cells[k:k + _BATCH], at, normals) + _EPS) - want) ** 2).sum(axis=1)
        for k in range(0, len(cells), _BATCH)])
    if prior is not None:
        cost = cost + (turn(cells[:, 2]) / prior_sd) ** 2

    def residual(x):
        r = np.log(predict(x, at, normals)[0] + _EPS) - want
        return r if prior is None else np.append(r, turn(x[2]) / prior_sd)

    best = min((least_squares(residual, cells[i], x_scale=[step_m, step_m, 0.1])
                for i in np.argsort(cost)[:starts]), key=lambda r: r.cost)
    return Fix(float(best.x[0]), float(best.x[1]), float(best.x[2]), float(best.cost))


def facing_face(fix: Fix, face: np.ndarray, reach_m: float = 0.1) -> np.ndarray:
    """The frame (4x4) of the located module's face that faces `face` (a 4x4 face frame):
    the most opposed normal, less a penalty per `reach_m` of distance."""

    def score(p: int) -> float:
        f = fix.pose @ geometry.face_pose(p)
        return float(-(f[:3, 0] @ face[:3, 0]) - np.linalg.norm(face[:3, 3] - f[:3, 3]) / reach_m)

    return fix.pose @ geometry.face_pose(max(mod.PORTS, key=score))
