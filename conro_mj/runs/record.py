"""Rerun recordings and MuJoCo videos of a run: what the IR layer saw, how discovery crawled
through the robot, what was identified, and how it walked.

One `Recorder` per run writes one .rrd file (headless; a viewer only when asked). Two
timelines: "sim_time" (gait time, s, 0 when the gait starts after settling) for the 3D scene
and the gait series, "link_time" (discovery's event clock, s) for the discovery frames,
arrows and graph. The robot's settled pose is also logged at link_time 0 so the 3D view is
populated while scrubbing discovery. Entities (module ids `m{ID}`, ports `m{ID}p{P}`):

- /world/robot/m{ID}/{passive,body,active}: Mesh3D (static) + Transform3D (sim_time)
- /world/robot/m{ID}/body/label: Points3D labelled with the ID, then "ID role"
- /world/ir/m{A}p{P}-m{B}p{Q}: LineStrips3D while the IR link exists, empty when it is gone
- /world/host, /world/host_cable: the host point and its cable to the host port
- /world/com, /world/com_path: centre of mass (sim_time) and its whole trajectory (static)
- /world/discovery/m{A}p{P}: Arrows3D, the frame the port is sending (link_time)
- /discovery/messages: TextLog, one row per message counted in DiscoveryResult.messages
- /discovery/frames: TextLog, one row per frame on the air (hops, acks, retries, losses)
- /discovery/graph: GraphNodes/GraphEdges, the adjacency growing in DFS order
- /discovery/C1, /discovery/C2: Image of the 0/1 matrices; /discovery/summary: TextDocument
- /identification: TextDocument; /gait/{yaw,pitch}/m{ID}/{target,measured}: Scalars (deg);
  /gait/speed (m/s), /gait/power (W): Scalars; /gait/summary: TextDocument

Transforms are buffered at the recording rate and sent as columns, so recording costs a small
fraction of the simulation.
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from functools import lru_cache
from pathlib import Path

import numpy as np

from conro_mj.physics.ir import HOST_ID, IRLinks
from conro_mj.robot import module as mod

APP_ID = "conro_mj"
RATE_HZ = 25.0  # 3D transforms per simulated second
FLUSH_S = 5.0  # send buffered columns every this many simulated seconds (live viewer)
LINK_INSET_M = 0.012  # link lines and arrows run between points this far inside the faces
HOST_DISTANCE_M = 0.25  # the host stands this far out from its port, on the floor
ARROW_STUB_M = 0.03  # length of the arrow of a frame sent into a port with no link
IMAGE_PIXELS = 128  # C1/C2 images are scaled up to about this many pixels across
SEGMENT_RGB = {"passive": (217, 217, 204), "body": (51, 89, 179), "active": (217, 140, 38)}
KIND_COLOR = {"GetId": (120, 200, 120), "IdReply": (60, 160, 60), "GetAdjList": (230, 120, 30),
              "AdjList": (40, 120, 230), "Ack": (150, 150, 150)}
LOST_COLOR = (220, 30, 30)
COMMAND = {"GetId": "GETID", "IdReply": "ID", "GetAdjList": "GETADJLIST", "AdjList": "ADJLIST",
           "Ack": "ACK"}
_EPS = 1e-9

Hook = Callable[..., None]


def recording_id(assembly, seconds: float, seed: int = 0, extra: str = "") -> str:
    """A UUID derived from the run's inputs: the same run gets the same recording id."""
    text = f"{assembly!r}|{seconds!r}|{seed}|{extra}"
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "conro_mj:" + text))


def default_path(robot: str, runs_dir: str | Path = "runs", now: datetime | None = None) -> Path:
    """runs/<YYYYmmdd-HHMMSS>_<robot>.rrd, the default place of a run's recording."""
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in robot) or "robot"
    return Path(runs_dir) / f"{stamp}_{safe}.rrd"


def read_binary_stl(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, triangles, vertex normals) of a binary STL, equal corners merged; a vertex
    normal is the normalised sum of its faces' unit normals. Plain numpy: no mesh library
    import during a run (trimesh's import swallows a Ctrl-C that lands in it)."""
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
    from conro_mj.robot.model import ASSETS_DIR

    return {seg: read_binary_stl(ASSETS_DIR / f"{seg}.stl") for seg in mod.SEGMENTS}


def blueprint():
    """The default layout: 3D robot and discovery log left; graph, matrices, series right."""
    import rerun.blueprint as rrb

    left = rrb.Vertical(
        rrb.Spatial3DView(name="Robot", origin="/world"),
        rrb.Tabs(rrb.TextLogView(name="Discovery messages", origin="/discovery/messages"),
                 rrb.TextLogView(name="All frames", origin="/discovery/frames")),
        row_shares=[3, 1])
    right = rrb.Vertical(
        rrb.Tabs(rrb.GraphView(name="Discovered adjacency", origin="/discovery/graph"),
                 rrb.Horizontal(rrb.Spatial2DView(name="C1", origin="/discovery/C1"),
                                rrb.Spatial2DView(name="C2", origin="/discovery/C2"),
                                name="C1 / C2"),
                 rrb.TextDocumentView(name="Identification", origin="/identification"),
                 rrb.TextDocumentView(name="Discovery summary", origin="/discovery/summary"),
                 rrb.TextDocumentView(name="Gait summary", origin="/gait/summary")),
        rrb.Tabs(rrb.TimeSeriesView(name="Yaw (deg)", origin="/gait/yaw"),
                 rrb.TimeSeriesView(name="Pitch (deg)", origin="/gait/pitch")),
        rrb.Horizontal(rrb.TimeSeriesView(name="Speed (m/s)", origin="/gait/speed"),
                       rrb.TimeSeriesView(name="Power (W)", origin="/gait/power")))
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[3, 2]),
                         rrb.TimePanel(timeline="sim_time"), collapse_panels=False)


def has_display() -> bool:
    """Whether a viewer window can open here (an X11 or Wayland display, or not Linux)."""
    import os
    import sys

    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def port_name(ref: tuple[int, int]) -> str:
    """Entity-safe name of a port: m7p3 (host: host)."""
    return "host" if ref[0] == HOST_ID else f"m{ref[0]}p{ref[1]}"


def link_name(a: tuple[int, int], b: tuple[int, int]) -> str:
    return f"{port_name(a)}-{port_name(b)}"


def ir_pairs(links: IRLinks) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """The infrared pairs of a links snapshot, without the host cable."""
    return [(a, b) for a, b in links.pairs() if HOST_ID not in (a[0], b[0])]


def matrix_image(c: np.ndarray) -> np.ndarray:
    """A 0/1 matrix as a grey image (1 black on white), each cell scaled to square pixels."""
    scale = max(1, IMAGE_PIXELS // max(1, c.shape[0]))
    img = np.where(np.asarray(c) > 0, 0, 255).astype(np.uint8)
    return np.kron(img, np.ones((scale, scale), dtype=np.uint8))


@dataclass
class _Buffers:
    """What the control hook collects between flushes (sent as columns)."""

    tick_t: list[float] = field(default_factory=list)
    pos: list[np.ndarray] = field(default_factory=list)  # (bodies, 3) per tick
    quat: list[np.ndarray] = field(default_factory=list)  # (bodies, 4) xyzw per tick
    com: list[np.ndarray] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)
    cable: list[np.ndarray] = field(default_factory=list)
    links: dict[str, list[tuple[float, np.ndarray | None]]] = field(default_factory=dict)
    ctrl_t: list[float] = field(default_factory=list)
    target: list[list[float]] = field(default_factory=list)  # modules x joints, rad
    measured: list[np.ndarray] = field(default_factory=list)
    power: list[float] = field(default_factory=list)

    def trim(self) -> None:
        """Cut each group of columns to its shortest list: a run interrupted (Ctrl-C) between
        two appends of one tick or command leaves one row half-filled; it is dropped."""
        groups = (["tick_t", "pos", "quat", "com", "speed"] + (["cable"] if self.cable else []),
                  ["ctrl_t", "target", "measured", "power"])
        for names in groups:
            n = min(len(getattr(self, k)) for k in names)
            for k in names:
                del getattr(self, k)[n:]


class Recorder:
    """One run's rerun recording. Use `on_control` as pipeline.walk's hook, then
    `log_discovery`, `log_identification`, `log_walk`, `close` (see `record_walk`)."""

    def __init__(self, path: str | Path, *, recording_id: str | None = None,
                 rate_hz: float = RATE_HZ, spawn_viewer: bool = False, app_id: str = APP_ID,
                 name: str | None = None):
        import rerun as rr

        if not rate_hz > 0:
            raise ValueError(f"recording rate must be positive, got {rate_hz}")
        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.period = 1.0 / rate_hz
        self.rec = rr.RecordingStream(app_id, recording_id=recording_id, send_properties=False)
        self.rec.set_log_time_enabled(False)  # no wall clock in the file
        self.rec.set_log_tick_enabled(False)
        self.viewer_error: str | None = None
        self._open_sinks(spawn_viewer)
        if name:
            self.rec.send_recording_name(name)
        self.started = False
        self._buf = _Buffers()
        self._next_tick = 0.0
        self._last_flush = 0.0
        self._last_links: IRLinks | None = None
        self._last_pairs: list = []
        self._styled: set[str] = set()
        self._prev_com: tuple[float, np.ndarray] | None = None
        self._joint_idx: tuple[list[int], np.ndarray, np.ndarray, np.ndarray] | None = None

    def _open_sinks(self, spawn_viewer: bool) -> None:
        """The file always; the viewer too when asked and possible (else `viewer_error`)."""
        rr, bp = self.rr, blueprint()
        if spawn_viewer and not has_display():
            self.viewer_error = "no display (DISPLAY and WAYLAND_DISPLAY unset): file only"
        elif spawn_viewer:
            try:
                self.rec.spawn(connect=False)
                self.rec.set_sinks(rr.FileSink(str(self.path)), rr.GrpcSink(),
                                   default_blueprint=bp)
                return
            except Exception as exc:  # no viewer binary or no display: keep the file
                self.viewer_error = f"{type(exc).__name__}: {exc}"
        self.rec.save(self.path, default_blueprint=bp)

    # --- time -----------------------------------------------------------------------------
    def at(self, sim_time: float | None = None, link_time: float | None = None) -> None:
        """Set exactly the given timelines for the next rec.log calls."""
        self.rec.reset_time()
        if sim_time is not None:
            self.rec.set_time("sim_time", duration=sim_time)
        if link_time is not None:
            self.rec.set_time("link_time", duration=link_time)

    # --- set-up at the settled pose ---------------------------------------------------------
    def start(self, sim, links: IRLinks) -> None:
        """Meshes, ID labels, host and the settled pose (link_time 0); port positions kept
        for discovery's arrows. Called by the first `on_control`, or directly."""
        rr, robot = self.rr, sim.robot
        self.modules = list(robot.modules)
        self._bodies = [(m, seg, robot.modules[m].body[seg])
                        for m in self.modules for seg in mod.SEGMENTS]
        self._body_ids = np.array([b for _, _, b in self._bodies])
        self.rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        meshes = segment_meshes()
        for m, seg, _ in self._bodies:
            v, f, n = meshes[seg]
            self.rec.log(f"/world/robot/m{m}/{seg}", rr.Mesh3D(
                vertex_positions=v, triangle_indices=f, vertex_normals=n,
                albedo_factor=(*SEGMENT_RGB[seg], 255)), static=True)
        self.port_pos, self.port_normal = self._ports(sim)
        self.port_inner = {r: p - LINK_INSET_M * self.port_normal[r]
                           for r, p in self.port_pos.items()}
        self.host = robot.assembly.host
        self.host_point = self._host_point() if self.host is not None else None
        self.at(link_time=0.0)
        self._log_labels({m: f"{m}" for m in self.modules})
        self._log_pose_now(sim)
        self._log_links_now(ir_pairs(links))
        if self.host_point is not None:
            self.rec.log("/world/host", rr.Points3D([self.host_point], radii=0.01,
                                                     colors=[(40, 40, 40)], labels=["host"]),
                         static=True)
            self.rec.log("/world/host_cable", rr.LineStrips3D(
                [[self.host_point, self.port_pos[(self.host.module, self.host.port)]]]))
            self.rec.log("/world/host_cable", rr.LineStrips3D.from_fields(
                radii=0.002, colors=[(30, 30, 30)]), static=True)
        self.started = True

    def rebind(self, sim) -> None:
        """Follow a rebuilt scene (a latch opened or closed): the same modules and entities,
        other body and joint indices. What is buffered is sent first."""
        self.flush()
        self._bodies = [(m, seg, sim.robot.modules[m].body[seg]) for m, seg, _ in self._bodies]
        self._body_ids = np.array([b for _, _, b in self._bodies])
        self._joint_idx = None

    def _ports(self, sim) -> tuple[dict, dict]:
        """World position and outward normal of every port face, now."""
        pos, normal = {}, {}
        for m, h in sim.robot.modules.items():
            for p, site in h.port_site.items():
                pos[(m, p)] = sim.data.site_xpos[site].copy()
                normal[(m, p)] = sim.data.site_xmat[site].reshape(3, 3)[:, 0].copy()
        return pos, normal

    def _host_point(self) -> np.ndarray:
        """A fixed point on the floor HOST_DISTANCE_M out from the host port."""
        ref = (self.host.module, self.host.port)
        out = self.port_normal[ref].copy()
        out[2] = 0.0
        n = np.linalg.norm(out)
        out = out / n if n > 1e-6 else np.array([1.0, 0.0, 0.0])
        p = self.port_pos[ref] + HOST_DISTANCE_M * out
        p[2] = 0.0
        return p

    def _log_labels(self, text: dict[int, str]) -> None:
        for m, label in text.items():
            self.rec.log(f"/world/robot/m{m}/body/label", self.rr.Points3D(
                [[0.0, 0.0, 0.02]], radii=0.002, labels=[label], show_labels=True))

    def _pose(self, sim) -> tuple[np.ndarray, np.ndarray]:
        """Segment body positions and xyzw quaternions from MuJoCo (wxyz)."""
        pos = sim.data.xpos[self._body_ids].copy()
        q = sim.data.xquat[self._body_ids]
        return pos, np.concatenate([q[:, 1:], q[:, :1]], axis=1)

    def _log_pose_now(self, sim) -> None:
        pos, quat = self._pose(sim)
        for (m, seg, _), p, q in zip(self._bodies, pos, quat, strict=True):
            self.rec.log(f"/world/robot/m{m}/{seg}",
                         self.rr.Transform3D(translation=p, quaternion=q))

    def _link_strip(self, a, b, sim=None) -> np.ndarray:
        """A segment across the link between points LINK_INSET_M inside both faces (docked
        faces coincide, so a face-to-face line would have no length)."""
        if sim is None:
            return np.array([self.port_inner[a], self.port_inner[b]])
        out = np.empty((2, 3))
        for k, (m, p) in enumerate((a, b)):
            site = sim.robot.modules[m].port_site[p]
            out[k] = sim.data.site_xpos[site] - LINK_INSET_M * sim.data.site_xmat[site][0::3]
        return out

    def _log_links_now(self, pairs) -> None:
        for a, b in pairs:
            self.rec.log(f"/world/ir/{link_name(a, b)}", self.rr.LineStrips3D(
                [self._link_strip(a, b)], radii=0.0015, colors=[(220, 40, 40)]))
        self._last_pairs = list(pairs)

    # --- during the gait ------------------------------------------------------------------
    def on_control(self, sim, t: float, targets: dict, links: IRLinks) -> None:
        """pipeline.walk's hook (50 Hz): joint series every call; pose, IR links, host
        cable and speed at the recording rate and whenever the IR links change."""
        if not self.started:
            self.start(sim, links)
        self._series(sim, t, targets)
        changed = links is not self._last_links and ir_pairs(links) != self._last_pairs
        self._last_links = links
        if t + _EPS >= self._next_tick or changed:
            self._tick(sim, t, ir_pairs(links) if changed else self._last_pairs)
            while self._next_tick <= t + _EPS:
                self._next_tick += self.period
        if t - self._last_flush >= FLUSH_S:
            self.flush()
            self._last_flush = t

    def _series(self, sim, t: float, targets: dict) -> None:
        if self._joint_idx is None:
            ids = sorted(targets)
            h = sim.robot.modules
            qpos = np.array([h[m].qpos[j] for m in ids for j in mod.JOINTS])
            acts = np.array([h[m].actuator[j] for m in ids for j in mod.JOINTS])
            dofs = np.array([h[m].dof[j] for m in ids for j in mod.JOINTS])
            self._joint_idx = (ids, qpos, acts, dofs)
        ids, qpos, acts, dofs = self._joint_idx
        b = self._buf
        b.ctrl_t.append(t)
        b.target.append([targets[m][j] for m in ids for j in mod.JOINTS])
        b.measured.append(sim.data.qpos[qpos])
        b.power.append(float(np.abs(sim.data.actuator_force[acts] * sim.data.qvel[dofs]).sum()))

    def _tick(self, sim, t: float, pairs) -> None:
        b = self._buf
        pos, quat = self._pose(sim)
        com = sim.com()
        speed = 0.0
        if self._prev_com is not None and t > self._prev_com[0]:
            d = com[:2] - self._prev_com[1][:2]
            speed = float(np.linalg.norm(d) / (t - self._prev_com[0]))
        self._prev_com = (t, com)
        b.tick_t.append(t)
        b.pos.append(pos)
        b.quat.append(quat)
        b.com.append(com)
        b.speed.append(speed)
        if self.host_point is not None:
            h = sim.robot.modules[self.host.module]
            b.cable.append(np.array([self.host_point,
                                     sim.data.site_xpos[h.port_site[self.host.port]]]))
        now = {link_name(a, c): (a, c) for a, c in pairs}
        for name in {link_name(a, c) for a, c in self._last_pairs} - now.keys():
            b.links.setdefault(name, []).append((t, None))
        for name, (a, c) in now.items():
            b.links.setdefault(name, []).append((t, self._link_strip(a, c, sim)))
        self._last_pairs = list(pairs)

    def flush(self) -> None:
        """Send the buffered series and transforms as columns and empty the buffers."""
        rr, b, rec = self.rr, self._buf, self.rec
        b.trim()
        if b.tick_t:
            idx = [rr.TimeColumn("sim_time", duration=np.array(b.tick_t))]
            pos, quat = np.stack(b.pos), np.stack(b.quat)
            for k, (m, seg, _) in enumerate(self._bodies):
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
        if b.ctrl_t:
            self._send_series(b)
        self._buf = _Buffers()

    def _send_link(self, name: str, rows) -> None:
        rr = self.rr
        strips = [s for _, s in rows if s is not None]
        strips = np.stack(strips) if strips else np.zeros((0, 2, 3))  # an array converts fast
        lengths = [0 if s is None else 1 for _, s in rows]
        idx = [rr.TimeColumn("sim_time", duration=np.array([t for t, _ in rows]))]
        cols = rr.LineStrips3D.columns(strips=strips).partition(lengths)  # 0: link gone
        self.rec.send_columns(f"/world/ir/{name}", indexes=idx, columns=cols)
        if name not in self._styled:
            self._styled.add(name)
            self.rec.log(f"/world/ir/{name}", rr.LineStrips3D.from_fields(
                radii=0.0015, colors=[(220, 40, 40)]), static=True)

    def _send_series(self, b: _Buffers) -> None:
        rr = self.rr
        idx = [rr.TimeColumn("sim_time", duration=np.array(b.ctrl_t))]
        ids, nj = self._joint_idx[0], len(mod.JOINTS)
        target = np.degrees(np.array(b.target)).reshape(-1, len(ids), nj)
        measured = np.degrees(np.array(b.measured)).reshape(-1, len(ids), nj)
        for i, m in enumerate(ids):
            for k, j in enumerate(mod.JOINTS):
                for what, arr in (("target", target), ("measured", measured)):
                    self.rec.send_columns(f"/gait/{j}/m{m}/{what}", indexes=idx,
                                          columns=rr.Scalars.columns(scalars=arr[:, i, k]))
        self.rec.send_columns("/gait/power", indexes=idx,
                              columns=rr.Scalars.columns(scalars=np.array(b.power)))

    # --- after the run ----------------------------------------------------------------------
    def log_discovery(self, result) -> None:
        """Every frame and message on link_time, arrows along the links, the growing graph,
        C1/C2 and a summary. Needs a result discovered with trace=True."""
        if result.messages and not result.trace:
            raise ValueError("the discovery result has no trace: discover with trace=True")
        self._log_events(result)
        self._log_arrows(result.trace)
        self._log_graph(result)
        rr = self.rr
        for name in ("C1", "C2"):
            self.rec.log(f"/discovery/{name}", rr.Image(matrix_image(getattr(result, name)),
                                                        magnification_filter="Nearest"),
                         static=True)
        self.rec.log("/discovery/summary", rr.TextDocument(discovery_text(result),
                                                           media_type="text/markdown"),
                     static=True)

    def _log_events(self, result) -> None:
        rr, trace = self.rr, result.trace
        frames = [(e.start, frame_text(e, result.routes), frame_level(e)) for e in trace]
        msgs = [(e.start, message_text(e, result.routes), "INFO") for e in trace if e.message]
        for entity, rows in (("/discovery/frames", frames), ("/discovery/messages", msgs)):
            if rows:
                t, text, level = zip(*rows, strict=True)
                self.rec.send_columns(entity, indexes=[rr.TimeColumn("link_time",
                                                                     duration=np.array(t))],
                                      columns=rr.TextLog.columns(text=list(text),
                                                                 level=list(level)))

    def _endpoint(self, ref) -> np.ndarray:
        return self.host_point if ref[0] == HOST_ID else self.port_inner[ref]

    def _log_arrows(self, trace) -> None:
        """Per sending port: an arrow across the link (inset point to inset point, settled
        pose) while the frame is on the air, nothing between frames."""
        rr = self.rr
        by_port: dict[tuple[int, int], list] = {}
        for e in trace:
            by_port.setdefault(e.sender, []).append(e)
        for sender, events in sorted(by_port.items()):
            if sender[0] == HOST_ID and self.host_point is None:
                continue
            times, origins, vectors, colors, lengths = [], [], [], [], []
            for k, e in enumerate(events):
                origin = self._endpoint(sender)
                if e.receiver is not None:
                    vec = self._endpoint(e.receiver) - origin
                elif sender[0] == HOST_ID:
                    vec = np.array([0.0, 0.0, ARROW_STUB_M])
                else:
                    vec = (LINK_INSET_M + ARROW_STUB_M) * self.port_normal[sender]
                times.append(e.start)
                origins.append(origin)
                vectors.append(vec)
                colors.append(LOST_COLOR if e.lost else KIND_COLOR.get(e.kind, (0, 0, 0)))
                lengths.append(1)
                if k + 1 == len(events) or events[k + 1].start > e.end + _EPS:
                    times.append(e.end)
                    lengths.append(0)
            cols = rr.Arrows3D.columns(origins=np.array(origins), vectors=np.array(vectors),
                                       colors=np.array(colors, dtype=np.uint8))
            self.rec.send_columns(f"/world/discovery/{port_name(sender)}",
                                  indexes=[rr.TimeColumn("link_time", duration=np.array(times))],
                                  columns=cols.partition(lengths))

    def _log_graph(self, result) -> None:
        """The host's list growing: a node when the host first asks it, an edge once a list
        naming it has reached the host and both ends are nodes. Final state also at sim_time 0."""
        steps = graph_steps(result)
        for t, nodes, edges in steps:
            self.at(link_time=t)
            self._log_graph_state(nodes, edges)
        final = steps[-1] if steps else (0.0, [], [])
        self.at(sim_time=0.0, link_time=max(final[0], result.link_time_s))
        self._log_graph_state(final[1], final[2])
        self.rec.reset_time()

    def _log_graph_state(self, nodes, edges) -> None:
        rr = self.rr
        labels = ["host" if n == HOST_ID else str(n) for n in nodes]
        self.rec.log("/discovery/graph",
                     rr.GraphNodes([str(n) for n in nodes], labels=labels),
                     rr.GraphEdges([(str(a), str(b)) for a, b in edges],
                                   graph_type="undirected"))

    def log_identification(self, who, link_time: float = 0.0, roles: dict | None = None,
                           gait_source: str | None = None) -> None:
        """The match and the gait's source as text; from sim_time 0 (and link_time
        `link_time`, discovery's end) each module labelled "ID role" (just "ID" if it has no
        role). `roles` is the mapping the gait runs through (default: the match's)."""
        text = identification_text(who, gait_source)
        self.rec.log("/identification", self.rr.TextDocument(text, media_type="text/markdown"),
                     static=True)
        if self.started:
            if roles is None:
                roles = who.mapping if who.match is not None else {}
            self.at(sim_time=0.0, link_time=link_time)
            self._log_labels({m: f"{m} {roles[m]}" if m in roles else f"{m}"
                              for m in self.modules})
            self.rec.reset_time()

    def log_walk(self, result, sim) -> None:
        """The final pose at the run's end, the centre-of-mass path and the gait summary."""
        rr = self.rr
        if self.started:
            self._tick(sim, float(result.seconds), self._last_pairs)
            self.flush()
        path = np.asarray(result.com_path)
        if len(path) > 1:
            self.rec.log("/world/com_path", rr.LineStrips3D([path], radii=0.001,
                                                            colors=[(20, 160, 20)]), static=True)
        self.rec.log("/gait/summary", rr.TextDocument(walk_text(result),
                                                      media_type="text/markdown"), static=True)

    def close(self) -> Path:
        """Send what is buffered and finish the file; returns its path."""
        self.flush()
        try:
            self.rec.flush()
        except RuntimeError as exc:  # a viewer that went away; the file sink is written
            self.viewer_error = f"{type(exc).__name__}: {exc}"
        self.rec.disconnect()
        return self.path


# --- text and graph helpers ---------------------------------------------------------------
def _where(ref) -> str:
    if ref is None:
        return "nothing"
    return "host" if ref[0] == HOST_ID else f"{ref[0]}.{ref[1]}"


def _hops(e, routes) -> tuple[int, int]:
    """(this hop, hops of the whole route) of a frame; 1/1 for one-hop frames."""
    p = getattr(e.frame, "payload", None)
    kind = type(p).__name__
    if kind == "GetAdjList":
        return len(p.back) + 1, len(p.back) + len(p.route) + 1
    if kind == "AdjList":
        n = max(len(routes.get(p.s_id, ())), len(p.route) + 1)
        return n - len(p.route), n
    return 1, 1


def _call(e) -> str:
    p = getattr(e.frame, "payload", None)
    kind = type(p).__name__
    if kind == "IdReply":
        return f"ID({p.id})"
    if kind == "GetAdjList":
        return f"GETADJLIST({p.m_id}, {p.s_id})"
    if kind == "AdjList":
        ports = ", ".join("-" if i is None else str(i) for i in p.ports)
        return f"ADJLIST({p.m_id}, {p.s_id}: [{ports}])"
    if kind == "Ack":
        return f"ACK({p.seq})"
    return COMMAND.get(e.kind, e.kind) + ("()" if e.kind == "GetId" else "")


def frame_text(e, routes) -> str:
    """One frame: command, from port, to port, hop i/n, lost."""
    i, n = _hops(e, routes)
    lost = " LOST" if e.lost else ""
    return f"{_call(e)} {_where(e.sender)} -> {_where(e.receiver)} hop {i}/{n}{lost}"


def frame_level(e) -> str:
    if e.lost:
        return "WARN"
    return "DEBUG" if e.kind == "Ack" else "INFO"


def message_text(e, routes) -> str:
    """One counted message: command, originating module, destination module, hops."""
    p = getattr(e.frame, "payload", None)
    kind = type(p).__name__
    src = "host" if e.sender[0] == HOST_ID else str(e.sender[0])
    if kind == "GetAdjList":
        dst, n = str(p.s_id), len(routes.get(p.s_id, ())) or 1
    elif kind == "AdjList":
        dst, n = ("host" if p.m_id == HOST_ID else str(p.m_id)), len(routes.get(p.s_id, ())) or 1
    else:
        dst = "nothing" if e.receiver is None else (
            "host" if e.receiver[0] == HOST_ID else str(e.receiver[0]))
        n = 1
    lost = " (first hop lost)" if e.lost else ""
    return f"{_call(e)} {src} -> {dst}, {n} hop{'s' if n != 1 else ''}{lost}"


def adjacency_edges(adjacency) -> list[tuple[int, int]]:
    """Undirected module pairs named in the adjacency lists, each once, sorted."""
    out = set()
    for m, ids in adjacency.items():
        for n in ids or ():
            if n is not None and n != m:
                out.add((min(m, n), max(m, n)))
    return sorted(out)


def graph_steps(result) -> list[tuple[float, list[int], list[tuple[int, int]]]]:
    """(link time, nodes in DFS order, edges) each time the host's picture grows."""
    asked: dict[int, float] = {HOST_ID: 0.0}
    heard: dict[int, float] = {}
    for e in result.trace:
        p = getattr(e.frame, "payload", None)
        kind = type(p).__name__
        if kind == "GetAdjList" and e.sender[0] == HOST_ID:
            asked.setdefault(p.s_id, e.start)
        elif e.receiver is not None and e.receiver[0] == HOST_ID and not e.lost:
            if kind == "AdjList" and not p.route:
                heard.setdefault(p.s_id, e.end)
            elif kind == "IdReply":
                heard.setdefault(HOST_ID, e.end)
    end = result.link_time_s
    node_t = {m: asked.get(m, end) for m in result.order}
    edge_t = {}
    for a, b in adjacency_edges(result.adjacency):
        said = min(heard.get(a, math.inf), heard.get(b, math.inf))
        edge_t[(a, b)] = max(node_t.get(a, end), node_t.get(b, end), min(said, end))
    times = sorted(set(node_t.values()) | set(edge_t.values()))
    return [(t, [m for m in result.order if node_t[m] <= t],
             sorted(e for e, te in edge_t.items() if te <= t)) for t in times]


def discovery_text(r) -> str:
    lines = [f"**Discovery** {'complete' if r.complete else 'INCOMPLETE'}",
             f"- DFS order: {' '.join(map(str, r.order))}",
             f"- messages {r.messages}, hops {r.hops}, retries {r.retries}, "
             f"probes of free ports {r.probes}, frames {r.stats.frames}, lost {r.stats.lost}",
             f"- link time {r.link_time_s:.3f} s"]
    lines += [f"- missing: {r.missing}"] if r.missing else []
    lines += [f"- not reached: {r.not_reached}"] if r.not_reached else []
    lines += [f"- note: {n}" for n in r.notes] + [f"- differs from plan: {d}"
                                                   for d in r.differences]
    return "\n".join(lines)


def identification_text(who, gait_source: str | None = None) -> str:
    if who.match is None:
        near = ", ".join(f"{n} ({s:.2f})" for n, s in who.nearest) or "none"
        gait = ("\n\ngait: **synthesized** from the discovered structure"
                if gait_source == "synthesized" else "\n\nno gait")
        return f"**Unknown configuration**\n\nnearest: {near}{gait}\n\nkey `{who.key}`"
    roles = "\n".join(f"- module {m}: {r}" for m, r in sorted(who.mapping.items()))
    source = f"\n\ngait: **{gait_source}**" if gait_source else ""
    return (f"**Identified: {who.match}** ({who.automorphisms} automorphisms)\n\n{roles}"
            f"{source}\n\nkey `{who.key}`")


def walk_text(w) -> str:
    return (f"**Gait** {w.seconds:.2f} s: {w.distance_m:.3f} m along the heading "
            f"({w.speed_mps:.3f} m/s), heading error {w.heading_error_deg:.1f} deg, "
            f"tipped {w.tipped}, mean power {w.mean_power_w:.3f} W, "
            f"cost of transport {w.cost_of_transport:.2f}")


# --- the whole run --------------------------------------------------------------------------
def chain(*hooks: Hook | None) -> Hook:
    """One control hook calling several in turn (None entries skipped)."""
    live = [h for h in hooks if h is not None]

    def hook(sim, t, targets, links):
        for h in live:
            h(sim, t, targets, links)

    return hook


def record_walk(assembly, path: str | Path, seconds: float, catalog=None,
                rate_hz: float = RATE_HZ, *, spawn_viewer: bool = False, name: str | None = None,
                video: str | Path | None = None, fps: int = 30, width: int = 640,
                height: int = 480, shadows: bool = False, settle_s: float | None = None,
                progress: bool = False, **walk_options):
    """Run pipeline.walk with the recorder's hook (and a video, if asked), log discovery,
    identification and the gait, save. Returns (Walked, path of the .rrd).
    `walk_options` go to pipeline.walk (seed, gait_source, synth_params)."""
    from conro_mj.runs import pipeline

    friction = walk_options.get("friction")
    friction = mod.FLOOR_FRICTION if friction is None else friction
    options = sorted((k, repr(v)) for k, v in walk_options.items()
                     if k != "friction" and v is not None)
    extra = f"rate={rate_hz}|settle={settle_s}|friction={friction}"
    run_id = recording_id(assembly, seconds, extra=extra + (f"|{options}" if options else ""))
    rec = Recorder(path, recording_id=run_id,
                   rate_hz=rate_hz, spawn_viewer=spawn_viewer, name=name)
    film = (Filmer(video, fps, width, height, shadows=shadows, seconds=seconds)
            if video is not None else None)
    kw = {k: v for k, v in walk_options.items() if k != "friction"}
    if settle_s is not None:
        kw["settle_s"] = settle_s
    try:
        walked = pipeline.walk(assembly, seconds, catalog, trace=True, progress=progress,
                               friction=friction,
                               on_control=chain(rec.on_control, film and film.on_control), **kw)
        sensed = walked.sensed
        if not rec.started:  # unknown robot: no gait, the settled pose only
            rec.start(sensed.sim, sensed.links)
        rec.log_discovery(walked.discovery)
        rec.log_identification(walked.identification, walked.discovery.link_time_s,
                               roles=walked.mapping, gait_source=walked.gait_source)
        if walked.walk is not None:
            rec.log_walk(walked.walk, sensed.sim)
        if film is not None and film.frames == 0:
            film.frame(sensed.sim)
    finally:
        if film is not None:
            film.close()
        out = rec.close()
    if rec.viewer_error:  # asked for a viewer and could not have one: say so
        import sys

        print(f"warning: {rec.viewer_error}; the recording is in {out}", file=sys.stderr)
    return walked, out


# --- video -------------------------------------------------------------------------------
# The fastest a Conro robot can plausibly travel, for sizing the filmed floor: 2.5x the
# fastest catalog gait (loop8, 0.39 m/s at any tested friction). Not physics: the floor
# plane collides everywhere; only its drawn part is finite.
MAX_PLAUSIBLE_SPEED = 1.0  # m/s
FLOOR_MARGIN = 2.0  # m of drawn floor beyond the farthest point the robot can reach


def filmed_floor_half_size(seconds: float, current: float = 0.0) -> float:
    """Half-width of a drawn floor the robot cannot leave in `seconds` (it starts at the
    origin), never smaller than `current`."""
    return max(current, FLOOR_MARGIN + MAX_PLAUSIBLE_SPEED * max(0.0, seconds))


class Filmer:
    """A control hook that renders a tracking-camera clip with mujoco.Renderer (EGL) at
    `fps` frames per simulated second and writes it as H.264 mp4 (imageio-ffmpeg).

    Shadows are off by default: on a CPU renderer (Mesa llvmpipe) they cost ~100 ms a
    640x480 frame instead of ~20 ms. `seconds` (the run's gait time) widens the drawn floor
    so the robot never reaches its edge (filmed_floor_half_size)."""

    def __init__(self, path: str | Path, fps: int = 30, width: int = 640, height: int = 480,
                 distance: float | None = None, shadows: bool = False,
                 seconds: float | None = None):
        if width % 2 or height % 2 or width < 16 or height < 16:
            raise ValueError(f"video size {width}x{height}: both must be even and >= 16")
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps, self.width, self.height, self.distance = fps, width, height, distance
        self.shadows = shadows
        self.seconds = seconds
        self.frames = 0
        self._next = 0.0
        self._renderer = None
        self._writer = None

    def _open(self, sim) -> None:
        import imageio.v2 as imageio
        import mujoco

        if self.seconds is not None:
            floor = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
            if floor >= 0:  # drawn size only: a plane collides everywhere
                half = filmed_floor_half_size(self.seconds + 1.0, sim.model.geom_size[floor, 0])
                sim.model.geom_size[floor, :2] = half
        vis = sim.model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, self.width), max(vis.offheight,
                                                                         self.height)
        try:
            self._renderer = mujoco.Renderer(sim.model, self.height, self.width)
        except mujoco.FatalError as exc:
            raise RuntimeError(f"MuJoCo cannot render ({exc}); set MUJOCO_GL=egl before "
                               "mujoco is first imported (import conro_mj first)") from exc
        self._shadow_flag = mujoco.mjtRndFlag.mjRND_SHADOW
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.azimuth, self._camera.elevation = 135.0, -25.0
        if self.distance is None:  # frame the whole robot: 1.8 x its size, at least 0.5 m
            centres = np.array([sim.data.xpos[h.body["body"]] for h in sim.robot.modules.values()])
            size = float(np.ptp(centres, axis=0).max()) + mod.LENGTH
            self.distance = max(0.5, 1.8 * size)
        self._writer = imageio.get_writer(self.path, fps=self.fps, codec="libx264",
                                          macro_block_size=2, ffmpeg_log_level="error")

    def on_control(self, sim, t: float, targets=None, links=None) -> None:
        """Render a frame whenever another 1/fps of gait time has passed."""
        if t + _EPS >= self._next:
            self.frame(sim)
            while self._next <= t + _EPS:
                self._next += 1.0 / self.fps

    def frame(self, sim) -> None:
        """Render the current state, the camera looking at the robot's centre of mass."""
        if self._renderer is None:
            self._open(sim)
        self._camera.lookat[:] = sim.com()
        self._camera.distance = self.distance
        self._renderer.update_scene(sim.data, self._camera)
        self._renderer.scene.flags[self._shadow_flag] = self.shadows
        self._writer.append_data(self._renderer.render())
        self.frames += 1

    def close(self) -> Path:
        if self._writer is not None:
            self._writer.close()
        if self._renderer is not None:
            self._renderer.close()
        return self.path


def render_video(source, path: str | Path, seconds: float, fps: int = 30, width: int = 640,
                 height: int = 480, catalog=None, shadows: bool = False,
                 progress: bool = False, **walk_options):
    """Walk an Assembly and film it; returns (Walked, path). A finished `Walked` cannot be
    filmed (its states are gone): pass video= to record_walk to film a recorded run.
    `walk_options` go to pipeline.walk."""
    from conro_mj.robot.assembly import Assembly
    from conro_mj.runs import pipeline

    if not isinstance(source, Assembly):
        raise TypeError("render_video needs an Assembly; to film a run while recording it, "
                        "use record_walk(..., video=path)")
    film = Filmer(path, fps, width, height, shadows=shadows, seconds=seconds)
    try:
        walked = pipeline.walk(source, seconds, catalog, on_control=film.on_control,
                               progress=progress, **walk_options)
        if film.frames == 0:
            film.frame(walked.sensed.sim)
    finally:
        film.close()
    return walked, Path(path)
