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

The work is split as dm_control splits an Entity from its Observables: this module holds
the stream (file and viewer sinks, the blueprint, the recording id) and the public faces
(`Recorder`, `record_walk`, and the video's `Filmer` and `render_video` from
record_video.py); record_scene.py writes the robot and its gait (/world, /gait),
record_discovery.py what discovery found (/discovery, /world/discovery, /identification).
Both loggers write to the one stream the Recorder opened and share the `Scene` it takes of
the settled robot.
"""

from __future__ import annotations

import os
import sys
import uuid
from collections.abc import Mapping
from contextlib import nullcontext
from datetime import datetime
from pathlib import Path
from typing import Protocol

import rerun as rr
import rerun.blueprint as rrb

from conro_mj.paths import Staged
from conro_mj.physics.ir import IRLinks
from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.robot.assembly import Assembly
from conro_mj.runs import pipeline
from conro_mj.runs.record_discovery import DiscoveryLogger
from conro_mj.runs.record_scene import SceneLogger, set_time
from conro_mj.runs.record_video import (
    MAX_PLAUSIBLE_SPEED,
    Filmer,
    filmed_floor_half_size,
    render_video,
)

__all__ = [
    "APP_ID", "FLUSH_TIMEOUT_S", "MAX_PLAUSIBLE_SPEED", "RATE_HZ", "Filmer", "Hook", "Recorder",
    "blueprint",
    "chain", "default_path", "filmed_floor_half_size", "has_display", "record_walk",
    "recording_id", "render_video", "writer_stuck",
]

APP_ID = "conro_mj"
RATE_HZ = 25.0  # 3D transforms per simulated second
# s the final flush may take; a recording of a 20 s walk flushes in well under a second, and
# a flush still waiting after this long means rerun's writer thread died on a failed write
FLUSH_TIMEOUT_S = 10.0


class Hook(Protocol):
    """A control hook: pipeline.walk calls it at every control update (50 Hz) with the
    simulation, the gait time (s), the targets (module id -> joint -> rad) and the IR links
    of that moment. `Recorder.on_control` and `Filmer.on_control` are hooks."""

    def __call__(self, sim: Sim, t: float, targets: Mapping[int, Mapping[str, float]],
                 links: IRLinks, /) -> None: ...


def recording_id(assembly, seconds: float, seed: int = 0, extra: str = "") -> str:
    """A UUID derived from the run's inputs: the same run gets the same recording id."""
    text = f"{assembly!r}|{seconds!r}|{seed}|{extra}"
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "conro_mj:" + text))


def default_path(robot: str, runs_dir: str | Path = "runs", now: datetime | None = None) -> Path:
    """runs/<YYYYmmdd-HHMMSS>_<robot>.rrd, the default place of a run's recording."""
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in robot) or "robot"
    return Path(runs_dir) / f"{stamp}_{safe}.rrd"


def blueprint() -> rrb.Blueprint:
    """The default layout: 3D robot and discovery log left; graph, matrices, series right."""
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
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class Recorder:
    """One run's rerun recording. Use `on_control` as pipeline.walk's hook, then
    `log_discovery`, `log_identification`, `log_walk`, and close it (see `record_walk`):

        with Recorder(path) as rec:
            walked = pipeline.walk(assembly, 5.0, on_control=rec.on_control, trace=True)
            rec.log_discovery(walked.discovery)

    The block's end sends what is buffered and finishes the file, also when an exception
    (a Ctrl-C) ends it: the file stays readable up to the last whole control step.

    Args:
        path: the .rrd to write (its folder is made); it is written beside, as a hidden
            temporary file, and renamed onto `path` when closed (paths.Staged).
        recording_id: the recording's id (see `recording_id`); None: a random one.
        rate_hz: 3D poses per simulated second.
        spawn_viewer: also stream to a rerun viewer if one can open (else `viewer_error`
            says why not, and only the file is written).
        app_id: rerun's application id.
        name: the recording's name in the viewer.

    Raises:
        ValueError: `rate_hz` is not positive.
        WriteError: the file cannot be started (disk full, no permission).
    """

    def __init__(self, path: str | Path, *, recording_id: str | None = None,
                 rate_hz: float = RATE_HZ, spawn_viewer: bool = False, app_id: str = APP_ID,
                 name: str | None = None):
        if not rate_hz > 0:
            raise ValueError(f"recording rate must be positive, got {rate_hz}")
        self.path = Path(path)
        self._out = Staged(self.path, "the recording")  # renamed onto path when closed
        self.period = 1.0 / rate_hz
        self.rec = rr.RecordingStream(app_id, recording_id=recording_id, send_properties=False)
        self.rec.set_log_time_enabled(False)  # no wall clock in the file
        self.rec.set_log_tick_enabled(False)
        self.viewer_error: str | None = None
        self._open_sinks(spawn_viewer)
        if name:
            self.rec.send_recording_name(name)
        self.scene_logger = SceneLogger(self.rec, self.period)
        self.discovery_logger = DiscoveryLogger(self.rec)
        self._closed = False

    def _open_sinks(self, spawn_viewer: bool) -> None:
        """The file always; the viewer too when asked and possible (else `viewer_error`)."""
        bp = blueprint()
        if spawn_viewer and not has_display():
            self.viewer_error = "no display (DISPLAY and WAYLAND_DISPLAY unset): file only"
        elif spawn_viewer:
            try:
                self.rec.spawn(connect=False)
                self.rec.set_sinks(rr.FileSink(str(self._out.tmp)), rr.GrpcSink(),
                                   default_blueprint=bp)
                return
            except Exception as exc:  # no viewer binary or no display: keep the file
                self.viewer_error = f"{type(exc).__name__}: {exc}"
        try:
            self.rec.save(self._out.tmp, default_blueprint=bp)
        except RuntimeError as exc:  # e.g. "Failed to write: No space left on device"
            raise self._out.failed(exc) from None

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def started(self) -> bool:
        """Whether the settled scene is logged (by `start` or the first `on_control`)."""
        return self.scene_logger.scene is not None

    def at(self, sim_time: float | None = None, link_time: float | None = None) -> None:
        """Set exactly the given timelines (s) for the next `rec.log` calls."""
        set_time(self.rec, sim_time, link_time)

    def start(self, sim: Sim, links: IRLinks) -> None:
        """Meshes, ID labels, host and the settled pose (link_time 0); port positions kept
        for discovery's arrows. Called by the first `on_control`, or directly."""
        self.scene_logger.start(sim, links)

    def rebind(self, sim: Sim) -> None:
        """Follow a rebuilt scene (a latch opened or closed): the same modules and entities,
        other body and joint indices. What is buffered is sent first."""
        self.scene_logger.rebind(sim)

    def on_control(self, sim: Sim, t: float, targets: Mapping[int, Mapping[str, float]],
                   links: IRLinks) -> None:
        """pipeline.walk's hook (50 Hz): joint series every call; pose, IR links, host
        cable and speed at the recording rate and whenever the IR links change."""
        if not self.started:
            self.start(sim, links)
        self.scene_logger.on_control(sim, t, targets, links)

    def flush(self) -> None:
        """Send the buffered series and transforms as columns and empty the buffers."""
        self.scene_logger.flush()

    def log_discovery(self, result) -> None:
        """Every frame and message on link_time, arrows along the links, the growing graph,
        C1/C2 and a summary.

        Args:
            result: a DiscoveryResult discovered with trace=True, of the robot `start` saw.

        Raises:
            ValueError: the result has messages but no trace.
            RuntimeError: the scene is not started (the arrows need it).
        """
        if not self.started:
            raise RuntimeError("log_discovery needs the settled scene: call start first")
        self.discovery_logger.log(result, self.scene_logger.scene)

    def log_identification(self, who, link_time: float = 0.0, roles: dict | None = None,
                           gait_source: str | None = None) -> None:
        """The match and the gait's source as text; from sim_time 0 (and link_time
        `link_time`, discovery's end) each module labelled "ID role" (just "ID" if it has no
        role). `roles` is the mapping the gait runs through (default: the match's)."""
        self.discovery_logger.log_identification(who, gait_source)
        if self.started:
            if roles is None:
                roles = who.mapping if who.match is not None else {}
            self.scene_logger.log_roles(roles, link_time)

    def log_walk(self, result, sim: Sim) -> None:
        """The final pose at the run's end, the centre-of-mass path and the gait summary."""
        self.scene_logger.log_walk(result, sim)

    def close(self) -> Path:
        """Send what is buffered, finish the file and move it onto `path`; returns the path.
        A second call does nothing.

        Raises:
            WriteError: the file could not be written (disk full, its folder gone); nothing
                is left at `path`.
        """
        if self._closed:
            return self.path
        self._closed = True
        failed = None
        try:
            self.flush()
            # bounded: once its file-writer thread has died on a failed write, rerun's flush
            # can wait for it for ever
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:
            if _file_sink_failed(exc) or "time" in str(exc).lower():
                failed = exc
            else:  # a viewer that went away; the file sink is written
                self.viewer_error = f"{type(exc).__name__}: {exc}"
        if failed is None:
            self.rec.disconnect()
        else:  # rerun's disconnect waits on the dead writer too: given up after a while
            import threading

            stuck = threading.Thread(target=self.rec.disconnect, daemon=True)
            stuck.start()
            stuck.join(FLUSH_TIMEOUT_S / 2)
            if stuck.is_alive():
                _STUCK.append(self.path)
            raise self._out.failed(failed) from None
        return self._out.commit()


_STUCK: list[Path] = []  # recordings whose rerun writer never finished after a failed write


def writer_stuck() -> bool:
    """Whether a failed recording left rerun's writer waiting for ever: the process can then
    only end without running its exit handlers (the command line does so)."""
    return bool(_STUCK)


def _file_sink_failed(exc: RuntimeError) -> bool:
    """Whether rerun's flush failed because its file sink could not write (its writer
    thread stopped: disk full, file too large), not because a viewer went away."""
    return "file" in str(exc).lower()


def chain(*hooks: Hook | None) -> Hook:
    """One control hook calling several in turn (None entries skipped)."""
    live = [h for h in hooks if h is not None]

    def hook(sim, t, targets, links):
        for h in live:
            h(sim, t, targets, links)

    return hook


def record_walk(assembly: Assembly, path: str | Path, seconds: float, *, catalog=None,
                rate_hz: float = RATE_HZ, spawn_viewer: bool = False, name: str | None = None,
                video: str | Path | None = None, fps: int = 30, width: int = 640,
                height: int = 480, shadows: bool = False, settle_s: float | None = None,
                progress: bool = False, **walk_options) -> tuple[pipeline.Walked, Path]:
    """Run pipeline.walk with the recorder's hook (and a video, if asked), log discovery,
    identification and the gait, save. A viewer asked for and not had is a warning on
    stderr.

    Args:
        assembly: the robot to walk.
        path: the .rrd to write.
        seconds: gait time (s).
        catalog: the catalog to identify against (None: the built-in one).
        rate_hz: 3D poses per simulated second.
        spawn_viewer, name: as for `Recorder`.
        video: also film the run into this .mp4 (`Filmer`, with fps, width, height, shadows).
        settle_s: settling time before discovery (None: pipeline.walk's default).
        progress: show a progress bar on stderr.
        **walk_options: go to pipeline.walk (seed, gait_source, synth_params, friction).

    Returns:
        (the Walked result, the path of the .rrd).

    Raises:
        ValueError: a bad `rate_hz`, video size or fps (before anything runs).
    """
    friction = walk_options.get("friction")
    friction = mod.FLOOR_FRICTION if friction is None else friction
    options = sorted((k, repr(v)) for k, v in walk_options.items()
                     if k != "friction" and v is not None)
    extra = f"rate={rate_hz}|settle={settle_s}|friction={friction}"
    run_id = recording_id(assembly, seconds, extra=extra + (f"|{options}" if options else ""))
    kw = {k: v for k, v in walk_options.items() if k != "friction"}
    if settle_s is not None:
        kw["settle_s"] = settle_s
    with (Recorder(path, recording_id=run_id, rate_hz=rate_hz, spawn_viewer=spawn_viewer,
                   name=name) as rec,
          Filmer(video, fps, width, height, shadows=shadows, seconds=seconds)
          if video is not None else nullcontext() as film):
        walked = pipeline.walk(assembly, seconds, catalog, trace=True, progress=progress,
                               friction=friction,
                               on_control=chain(rec.on_control, film and film.on_control),
                               on_gait=film and film.on_gait, **kw)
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
    if rec.viewer_error:  # asked for a viewer and could not have one: say so
        print(f"warning: {rec.viewer_error}; the recording is in {rec.path}", file=sys.stderr)
    return walked, rec.path
