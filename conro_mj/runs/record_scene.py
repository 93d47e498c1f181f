"""The robot in a recording: its 3D scene and its gait's series, on the "sim_time" timeline.

`Scene` is what the recording learns of the robot once, at its settled pose (segment bodies,
port faces, the host's point on the floor); the scene logger and the discovery logger
(record_discovery.py) share it. `SceneLogger` writes the /world and /gait entities of the
list in record.py: meshes (static), segment transforms, IR link lines, the host cable, the
centre of mass and speed, the ID and role labels; `GaitSeries` the joint targets, measured
angles and power. Both buffer what the control hook sees at 50 Hz and send it as columns
(`flush`), so recording costs a small fraction of the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import rerun as rr

from conro_mj.control.gait import cost_text
from conro_mj.physics.ir import HOST_ID, IRLinks
from conro_mj.robot import module as mod
from conro_mj.robot.assembly import Host
from conro_mj.robot.model import ASSETS_DIR

__all__ = [
    "FLUSH_S", "HOST_DISTANCE_M", "LINK_INSET_M", "SEGMENT_RGB", "TIME_EPS_S", "GaitSeries",
    "Scene", "SceneLogger", "ir_pairs", "link_name", "port_name", "read_binary_stl",
    "segment_meshes", "set_time", "walk_text",
]

FLUSH_S = 5.0  # send buffered columns every this many simulated seconds (live viewer)
LINK_INSET_M = 0.012  # link lines and arrows run between points this far inside the faces
HOST_DISTANCE_M = 0.25  # the host stands this far out from its port, on the floor
SEGMENT_RGB = {"passive": (217, 217, 204), "body": (51, 89, 179), "active": (217, 140, 38)}
TIME_EPS_S = 1e-9  # two times closer than this are the same instant
_LINK_STYLE = {"radii": 0.0015, "colors": [(220, 40, 40)]}


def set_time(rec: rr.RecordingStream, sim_time: float | None = None,
             link_time: float | None = None) -> None:
    """Set exactly the given timelines (seconds) for the next `rec.log` calls."""
    rec.reset_time()
    if sim_time is not None:
        rec.set_time("sim_time", duration=sim_time)
    if link_time is not None:
        rec.set_time("link_time", duration=link_time)


def read_binary_stl(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, triangles, vertex normals) of a binary STL, equal corners merged; a vertex
    normal is the normalised sum of its faces' unit normals. Plain numpy: no mesh library
    import during a run (trimesh's import swallows a Ctrl-C that lands in it).

    Args:
        path: a binary STL file.

    Returns:
        vertices (V, 3) float32, triangles (F, 3) uint32 indices into them, unit vertex
        normals (V, 3) float32.
    """
    data = path.read_bytes()
    n = int(np.frombuffer(data, np.uint32, 1, 80)[0])
    rec = np.frombuffer(data, np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)),
                                        ("attr", "<u2")]), n, 84)
    corners = rec["corners"].reshape(-1, 3)
    vertices, inverse = np.unique(corners, axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3).astype(np.uint32)
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face_n /= np.maximum(np.linalg.norm(face_n, axis=1, keepdims=True), 1e-12)
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return vertices.astype(np.float32), faces, normals.astype(np.float32)


@lru_cache(maxsize=1)
def segment_meshes() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(vertices, triangles, vertex normals) of each segment's STL, in the module frame."""
    return {seg: read_binary_stl(ASSETS_DIR / f"{seg}.stl") for seg in mod.SEGMENTS}


def port_name(ref: tuple[int, int]) -> str:
    """Entity-safe name of a port: m7p3 (host: host)."""
    return "host" if ref[0] == HOST_ID else f"m{ref[0]}p{ref[1]}"


def link_name(a: tuple[int, int], b: tuple[int, int]) -> str:
    """Entity-safe name of a link: m1p2-m5p1."""
    return f"{port_name(a)}-{port_name(b)}"


def ir_pairs(links: IRLinks) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """The infrared pairs of a links snapshot, without the host cable."""
    return [(a, b) for a, b in links.pairs() if HOST_ID not in (a[0], b[0])]


def walk_text(w) -> str:
    """The gait summary (markdown) of a WalkResult."""
    return (f"**Gait** {w.seconds:.2f} s: {w.distance_m:.3f} m along the heading "
            f"({w.speed_mps:.3f} m/s), heading error {w.heading_error_deg:.1f} deg, "
            f"tipped {w.tipped}, mean power {w.mean_power_w:.3f} W, {cost_text(w)}")


def _body_ids(bodies) -> np.ndarray:
    return np.array([b for _, _, b in bodies])


@dataclass
class Scene:
    """What the recording knows of the robot, taken once at its settled pose.

    `bodies` follow a rebuilt scene (`rebind`); the port geometry stays the settled one
    (discovery ran on it). Positions are world-frame metres, arrays of shape (3,)."""

    modules: list[int]  # module ids in the robot's order
    bodies: list[tuple[int, str, int]]  # (module, segment, MuJoCo body id)
    body_ids: np.ndarray  # (len(bodies),) the ids of `bodies`, for fancy indexing
    port_pos: dict[tuple[int, int], np.ndarray]  # every port face's centre
    port_normal: dict[tuple[int, int], np.ndarray]  # its outward unit normal
    port_inner: dict[tuple[int, int], np.ndarray]  # LINK_INSET_M inside the face
    host: Host | None  # the host cable's end on the robot
    host_point: np.ndarray | None  # the host, on the floor HOST_DISTANCE_M out from its port

    @classmethod
    def settled(cls, sim) -> Scene:
        """The scene of `sim` now (a Sim after settling)."""
        robot = sim.robot
        modules = list(robot.modules)
        bodies = [(m, seg, robot.modules[m].body[seg]) for m in modules for seg in mod.SEGMENTS]
        pos, normal = {}, {}
        for m, h in robot.modules.items():
            for p, site in h.port_site.items():
                pos[(m, p)] = sim.data.site_xpos[site].copy()
                normal[(m, p)] = sim.data.site_xmat[site].reshape(3, 3)[:, 0].copy()
        inner = {r: p - LINK_INSET_M * normal[r] for r, p in pos.items()}
        host = robot.assembly.host
        point = _host_point(pos, normal, host) if host is not None else None
        return cls(modules, bodies, _body_ids(bodies), pos, normal, inner, host, point)

    def rebind(self, sim) -> None:
        """Take the body indices of a rebuilt scene (same modules, other MjModel)."""
        self.bodies = [(m, seg, sim.robot.modules[m].body[seg]) for m, seg, _ in self.bodies]
        self.body_ids = _body_ids(self.bodies)

    def pose(self, sim) -> tuple[np.ndarray, np.ndarray]:
        """Segment body positions (B, 3) and xyzw quaternions (B, 4) from MuJoCo (wxyz)."""
        pos = sim.data.xpos[self.body_ids].copy()
        q = sim.data.xquat[self.body_ids]
        return pos, np.concatenate([q[:, 1:], q[:, :1]], axis=1)

    def link_strip(self, a, b, sim=None) -> np.ndarray:
        """(2, 3): a segment across the link between points LINK_INSET_M inside both faces
        (docked faces coincide, so a face-to-face line would have no length); at the settled
        pose, or in `sim` now."""
        if sim is None:
            return np.array([self.port_inner[a], self.port_inner[b]])
        out = np.empty((2, 3))
        for k, (m, p) in enumerate((a, b)):
            site = sim.robot.modules[m].port_site[p]
            out[k] = sim.data.site_xpos[site] - LINK_INSET_M * sim.data.site_xmat[site][0::3]
        return out

    def endpoint(self, ref: tuple[int, int]) -> np.ndarray:
        """Where a frame leaves or arrives: the host's point, or inside the port's face."""
        return self.host_point if ref[0] == HOST_ID else self.port_inner[ref]


def _host_point(pos, normal, host: Host) -> np.ndarray:
    """A fixed point on the floor HOST_DISTANCE_M out from the host port."""
    ref = (host.module, host.port)
    out = normal[ref].copy()
    out[2] = 0.0
    n = np.linalg.norm(out)
    out = out / n if n > 1e-6 else np.array([1.0, 0.0, 0.0])
    p = pos[ref] + HOST_DISTANCE_M * out
    p[2] = 0.0
    return p


@dataclass
class _Ticks:
    """What the scene collects at the recording rate between flushes (sent as columns)."""

    t: list[float] = field(default_factory=list)
    pos: list[np.ndarray] = field(default_factory=list)  # (bodies, 3) per tick
    quat: list[np.ndarray] = field(default_factory=list)  # (bodies, 4) xyzw per tick
    com: list[np.ndarray] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)
    cable: list[np.ndarray] = field(default_factory=list)
    links: dict[str, list[tuple[float, np.ndarray | None]]] = field(default_factory=dict)

    def trim(self) -> None:
        """Cut the columns to the shortest: a run interrupted (Ctrl-C) between two appends of
        one tick leaves it half-filled; it is dropped."""
        names = ["t", "pos", "quat", "com", "speed"] + (["cable"] if self.cable else [])
        n = min(len(getattr(self, k)) for k in names)
        for k in names:
            del getattr(self, k)[n:]


class GaitSeries:
    """The joint targets and measured angles (sent in degrees) and the servos' power, every
    control update, buffered until `send`."""

    def __init__(self) -> None:
        self._index: tuple[list[int], np.ndarray, np.ndarray, np.ndarray] | None = None
        self._clear()

    def _clear(self) -> None:
        self.t: list[float] = []
        self.target: list[list[float]] = []  # modules x joints, rad
        self.measured: list[np.ndarray] = []
        self.power: list[float] = []

    def rebind(self) -> None:
        """Forget the joint indices (a rebuilt scene has others); taken again next update."""
        self._index = None

    def append(self, sim, t: float, targets: dict) -> None:
        """One control update: `targets[module][joint]` (rad) and what the joints are at."""
        if self._index is None:
            ids = sorted(targets)
            h = sim.robot.modules
            qpos = np.array([h[m].qpos[j] for m in ids for j in mod.JOINTS])
            acts = np.array([h[m].actuator[j] for m in ids for j in mod.JOINTS])
            dofs = np.array([h[m].dof[j] for m in ids for j in mod.JOINTS])
            self._index = (ids, qpos, acts, dofs)
        ids, qpos, acts, dofs = self._index
        self.t.append(t)
        self.target.append([targets[m][j] for m in ids for j in mod.JOINTS])
        self.measured.append(sim.data.qpos[qpos])
        self.power.append(float(np.abs(sim.data.actuator_force[acts] * sim.data.qvel[dofs])
                                .sum()))

    def send(self, rec: rr.RecordingStream) -> None:
        """/gait/{yaw,pitch}/m{ID}/{target,measured} and /gait/power as columns; then empty."""
        n = min(len(self.t), len(self.target), len(self.measured), len(self.power))
        if n:  # an interrupted update leaves its row half-filled: it is dropped
            idx = [rr.TimeColumn("sim_time", duration=np.array(self.t[:n]))]
            ids, nj = self._index[0], len(mod.JOINTS)
            target = np.degrees(np.array(self.target[:n])).reshape(-1, len(ids), nj)
            measured = np.degrees(np.array(self.measured[:n])).reshape(-1, len(ids), nj)
            for i, m in enumerate(ids):
                for k, j in enumerate(mod.JOINTS):
                    for what, arr in (("target", target), ("measured", measured)):
                        rec.send_columns(f"/gait/{j}/m{m}/{what}", indexes=idx,
                                         columns=rr.Scalars.columns(scalars=arr[:, i, k]))
            rec.send_columns("/gait/power", indexes=idx,
                             columns=rr.Scalars.columns(scalars=np.array(self.power[:n])))
        self._clear()


class SceneLogger:
    """The 3D robot and its gait on one recording stream. `start` at the settled pose, then
    `on_control` at every control update; `flush` sends what is buffered.

    Args:
        rec: the stream (shared with the discovery logger).
        period: seconds of gait time between two logged poses.
    """

    def __init__(self, rec: rr.RecordingStream, period: float):
        self.rec = rec
        self.period = period
        self.scene: Scene | None = None  # set by `start`
        self.series = GaitSeries()
        self._ticks = _Ticks()
        self._next_tick = 0.0
        self._last_flush = 0.0
        self._last_links: IRLinks | None = None
        self._last_pairs: list = []
        self._styled: set[str] = set()  # IR link entities whose line style is logged
        self._prev_com: tuple[float, np.ndarray] | None = None

    # --- set-up at the settled pose ---------------------------------------------------------
    def start(self, sim, links: IRLinks) -> Scene:
        """Meshes, ID labels, host and the settled pose (link_time 0); returns the Scene."""
        rec, scene = self.rec, Scene.settled(sim)
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        meshes = segment_meshes()
        for m, seg, _ in scene.bodies:
            v, f, n = meshes[seg]
            rec.log(f"/world/robot/m{m}/{seg}", rr.Mesh3D(
                vertex_positions=v, triangle_indices=f, vertex_normals=n,
                albedo_factor=(*SEGMENT_RGB[seg], 255)), static=True)
        set_time(rec, link_time=0.0)
        self.log_labels({m: f"{m}" for m in scene.modules})
        pos, quat = scene.pose(sim)
        for (m, seg, _), p, q in zip(scene.bodies, pos, quat, strict=True):
            rec.log(f"/world/robot/m{m}/{seg}", rr.Transform3D(translation=p, quaternion=q))
        self._last_pairs = ir_pairs(links)
        for a, b in self._last_pairs:
            rec.log(f"/world/ir/{link_name(a, b)}", rr.LineStrips3D(
                [scene.link_strip(a, b)], **_LINK_STYLE))
        if scene.host_point is not None:
            rec.log("/world/host", rr.Points3D([scene.host_point], radii=0.01,
                                               colors=[(40, 40, 40)], labels=["host"]),
                    static=True)
            rec.log("/world/host_cable", rr.LineStrips3D(
                [[scene.host_point, scene.port_pos[(scene.host.module, scene.host.port)]]]))
            rec.log("/world/host_cable", rr.LineStrips3D.from_fields(
                radii=0.002, colors=[(30, 30, 30)]), static=True)
        self.scene = scene
        return scene

    def rebind(self, sim) -> None:
        """Follow a rebuilt scene (a latch opened or closed): the same modules and entities,
        other body and joint indices. What is buffered is sent first."""
        self.flush()
        self.scene.rebind(sim)
        self.series.rebind()

    def log_labels(self, text: dict[int, str]) -> None:
        """Each module's label (module id -> text) at the times set on the stream."""
        for m, label in text.items():
            self.rec.log(f"/world/robot/m{m}/body/label", rr.Points3D(
                [[0.0, 0.0, 0.02]], radii=0.002, labels=[label], show_labels=True))

    # --- during the gait --------------------------------------------------------------------
    def on_control(self, sim, t: float, targets: dict, links: IRLinks) -> None:
        """Joint series every call; pose, IR links, host cable and speed at the recording
        rate and whenever the IR links change; a flush every FLUSH_S of gait time."""
        self.series.append(sim, t, targets)
        changed = links is not self._last_links and ir_pairs(links) != self._last_pairs
        self._last_links = links
        if t + TIME_EPS_S >= self._next_tick or changed:
            self.tick(sim, t, ir_pairs(links) if changed else self._last_pairs)
            while self._next_tick <= t + TIME_EPS_S:
                self._next_tick += self.period
        if t - self._last_flush >= FLUSH_S:
            self.flush()
            self._last_flush = t

    def tick(self, sim, t: float, pairs=None) -> None:
        """Buffer the pose, centre of mass, speed, host cable and IR links (`pairs`, default
        the last seen) at gait time `t`."""
        b, scene = self._ticks, self.scene
        pairs = self._last_pairs if pairs is None else pairs
        pos, quat = scene.pose(sim)
        com = sim.com()
        speed = 0.0
        if self._prev_com is not None and t > self._prev_com[0]:
            d = com[:2] - self._prev_com[1][:2]
            speed = float(np.linalg.norm(d) / (t - self._prev_com[0]))
        self._prev_com = (t, com)
        b.t.append(t)
        b.pos.append(pos)
        b.quat.append(quat)
        b.com.append(com)
        b.speed.append(speed)
        if scene.host_point is not None:
            h = sim.robot.modules[scene.host.module]
            b.cable.append(np.array([scene.host_point,
                                     sim.data.site_xpos[h.port_site[scene.host.port]]]))
        now = {link_name(a, c): (a, c) for a, c in pairs}
        for name in {link_name(a, c) for a, c in self._last_pairs} - now.keys():
            b.links.setdefault(name, []).append((t, None))
        for name, (a, c) in now.items():
            b.links.setdefault(name, []).append((t, scene.link_strip(a, c, sim)))
        self._last_pairs = list(pairs)

    def flush(self) -> None:
        """Send the buffered transforms and series as columns and empty the buffers."""
        rec, b = self.rec, self._ticks
        b.trim()
        if b.t:
            idx = [rr.TimeColumn("sim_time", duration=np.array(b.t))]
            pos, quat = np.stack(b.pos), np.stack(b.quat)
            for k, (m, seg, _) in enumerate(self.scene.bodies):
                rec.send_columns(f"/world/robot/m{m}/{seg}", indexes=idx,
                                 columns=rr.Transform3D.columns(translation=pos[:, k],
                                                                quaternion=quat[:, k]))
            rec.send_columns("/world/com", indexes=idx,
                             columns=rr.Points3D.columns(positions=np.stack(b.com)))
            rec.send_columns("/gait/speed", indexes=idx,
                             columns=rr.Scalars.columns(scalars=np.array(b.speed)))
            if b.cable:
                rec.send_columns("/world/host_cable", indexes=idx, columns=rr.LineStrips3D.columns(
                    strips=np.stack(b.cable)).partition([1] * len(b.cable)))  # (n, 2, 3): fast
        for name, rows in b.links.items():
            self._send_link(name, rows)
        self.series.send(rec)
        self._ticks = _Ticks()

    def _send_link(self, name: str, rows) -> None:
        strips = [s for _, s in rows if s is not None]
        strips = np.stack(strips) if strips else np.zeros((0, 2, 3))  # an array converts fast
        lengths = [0 if s is None else 1 for _, s in rows]
        idx = [rr.TimeColumn("sim_time", duration=np.array([t for t, _ in rows]))]
        cols = rr.LineStrips3D.columns(strips=strips).partition(lengths)  # 0: link gone
        self.rec.send_columns(f"/world/ir/{name}", indexes=idx, columns=cols)
        if name not in self._styled:
            self._styled.add(name)
            self.rec.log(f"/world/ir/{name}", rr.LineStrips3D.from_fields(**_LINK_STYLE),
                         static=True)

    # --- after the run ----------------------------------------------------------------------
    def log_roles(self, roles: dict[int, str], link_time: float) -> None:
        """From sim_time 0 (and `link_time`, discovery's end) each module labelled "ID role"
        (just "ID" if it has no role)."""
        set_time(self.rec, sim_time=0.0, link_time=link_time)
        self.log_labels({m: f"{m} {roles[m]}" if m in roles else f"{m}"
                         for m in self.scene.modules})
        self.rec.reset_time()

    def log_walk(self, result, sim) -> None:
        """The final pose at the run's end (if started), the centre-of-mass path and the gait
        summary."""
        if self.scene is not None:
            self.tick(sim, float(result.seconds))
            self.flush()
        path = np.asarray(result.com_path)
        if len(path) > 1:
            self.rec.log("/world/com_path", rr.LineStrips3D([path], radii=0.001,
                                                            colors=[(20, 160, 20)]), static=True)
        self.rec.log("/gait/summary", rr.TextDocument(walk_text(result),
                                                      media_type="text/markdown"), static=True)
