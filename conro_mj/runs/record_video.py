"""MuJoCo videos of a run: a tracking camera rendered with mujoco.Renderer (EGL), written as
H.264 mp4 (imageio-ffmpeg), each frame labelled with the time, what the host identified and
the run's events, and each module with its ID and role. `Filmer` is a control hook, like
record.Recorder; `render_video` walks an Assembly and films it; `ScenarioFilm` films a
scenario run. Nothing of rerun here.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from conro_mj.paths import Staged
from conro_mj.robot.assembly import Assembly
from conro_mj.runs import annotate, pipeline

__all__ = ["EVENT_SHOWN_S", "FLOOR_MARGIN", "MAX_PLAUSIBLE_SPEED", "Filmer", "ScenarioFilm",
           "draw_floor_to", "filmed_floor_half_size", "fit_offscreen", "framing", "picture",
           "render_video"]

# The fastest a Conro robot can plausibly travel, for sizing the filmed floor: 2.5x the
# fastest catalog gait (loop8, 0.39 m/s at any tested friction). Not physics: the floor
# plane collides everywhere; only its drawn part is finite.
MAX_PLAUSIBLE_SPEED = 1.0  # m/s
FLOOR_MARGIN = 2.0  # m of drawn floor beyond the farthest point the robot can reach
_EPS = 1e-9  # s: two gait times closer than this are the same instant
EVENT_SHOWN_S = 4.0  # s an event stays in a frame's caption
PICTURE_FLOOR_HALF_SIZE = 40.0  # m of floor drawn in a still: it reaches the horizon
FRAMING_FILL = 0.8  # the share of a frame's half-width or half-height the robot fills


def framing(sim, azimuth: float, elevation: float, aspect: float,
            fovy_deg: float | None = None) -> tuple[np.ndarray, float]:
    """Where a free camera at `azimuth`, `elevation` (deg, MuJoCo's convention) looks and
    from how far (m) so that the whole robot fills the middle FRAMING_FILL of a frame of
    `aspect` (width / height): the corners of the modules' collision boxes, seen in
    perspective through the vertical field of view `fovy_deg` (default the model's)."""
    m, d = sim.model, sim.data
    fovy = np.radians(m.vis.global_.fovy if fovy_deg is None else fovy_deg)
    boxes = np.nonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_BOX)[0]
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    corners = np.concatenate([
        d.geom_xpos[g] + (signs * m.geom_size[g]) @ d.geom_xmat[g].reshape(3, 3).T
        for g in boxes])
    mid = (corners.min(axis=0) + corners.max(axis=0)) / 2
    az, el = np.radians(azimuth), np.radians(elevation)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half_h = np.tan(fovy / 2)
    distance = float(np.linalg.norm(corners - mid, axis=1).max()) / np.sin(fovy / 2)
    for _ in range(4):  # perspective: the image's size goes about as 1 / distance
        rel = corners - (mid - distance * forward)
        depth = np.maximum(rel @ forward, 1e-3)
        spread = max(np.abs(rel @ right / depth).max() / (half_h * aspect),
                     np.abs(rel @ up / depth).max() / half_h)
        distance *= spread / FRAMING_FILL
    return mid, distance


def filmed_floor_half_size(seconds: float, current: float = 0.0) -> float:
    """Half-width (m) of a drawn floor the robot cannot leave in `seconds` (it starts at the
    origin), never smaller than `current`."""
    return max(current, FLOOR_MARGIN + MAX_PLAUSIBLE_SPEED * max(0.0, seconds))


def draw_floor_to(model: mujoco.MjModel, half: float) -> None:
    """Draw the floor at least `half` m from the origin each way (its drawn size only: a
    plane collides everywhere whatever its size); never shrinks it."""
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    if floor >= 0:
        model.geom_size[floor, :2] = np.maximum(model.geom_size[floor, :2], half)


def fit_offscreen(model: mujoco.MjModel, width: int, height: int) -> None:
    """Grow the model's offscreen framebuffer to hold width x height frames
    (mujoco.Renderer refuses larger ones)."""
    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)


def picture(sim, width: int = 800, height: int = 500, *, azimuth: float = 120.0,
            elevation: float = -28.0, shadows: bool = True, caption: list[str] = (),
            roles: dict[int, str] | None = None) -> np.ndarray:
    """A still (height x width x 3 uint8) of the robot as it stands in `sim`, the whole
    robot framed (`framing`), with shadows, the `caption` lines top left and, if `roles`
    is given, each module's ID and role on it."""
    fit_offscreen(sim.model, width, height)
    draw_floor_to(sim.model, PICTURE_FLOOR_HALF_SIZE)  # to the horizon
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:], camera.distance = framing(sim, azimuth, elevation, width / height)
    camera.azimuth, camera.elevation = azimuth, elevation
    with mujoco.Renderer(sim.model, height, width) as renderer:
        renderer.update_scene(sim.data, camera)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        image = renderer.render()
        tags = [] if roles is None else _module_tags(sim, renderer.scene, width, height, roles)
    return annotate.draw(image, list(caption), tags) if caption or tags else image


class Filmer:
    """A control hook that renders a tracking-camera clip at `fps` frames per simulated
    second and writes it as H.264 mp4. Use it with `with` (or call `close`): the file is
    finished when the block ends, also by an exception.

    Shadows are off by default: on a CPU renderer (Mesa llvmpipe) they cost ~100 ms a
    640x480 frame instead of ~20 ms. `seconds` (the run's gait time) widens the drawn floor
    so the robot never reaches its edge (filmed_floor_half_size).

    Args:
        path: the .mp4 to write (its folder is made); written beside as a hidden temporary
            file and renamed onto `path` when closed (paths.Staged).
        fps: frames per simulated second.
        width, height: frame size in pixels, both even and at least 16.
        distance: camera distance (m); None frames the whole robot.
        shadows: render shadows.
        seconds: the run's gait time, to size the drawn floor; None leaves it.
        labels: draw the time, the caption (`describe`), the events (`mark`) and each
            module's ID and role on the frames.

    Raises:
        ValueError: an odd or too small frame size, or fps not positive.
    """

    def __init__(self, path: str | Path, fps: int = 30, width: int = 640, height: int = 480,
                 distance: float | None = None, shadows: bool = False,
                 seconds: float | None = None, labels: bool = True):
        if width % 2 or height % 2 or width < 16 or height < 16:
            raise ValueError(f"video size {width}x{height}: both must be even and >= 16")
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.path = Path(path)
        self._out = Staged(self.path, "the video")  # renamed onto path when closed
        self.fps, self.width, self.height, self.distance = fps, width, height, distance
        self.shadows = shadows
        self.seconds = seconds
        self.labels = labels
        self.frames = 0
        self.title = ""
        self.roles: dict[int, str] = {}
        self.events: list[tuple[float, str]] = []
        self._next = 0.0
        self._renderer: mujoco.Renderer | None = None
        self._writer = None
        self._camera: mujoco.MjvCamera | None = None

    def __enter__(self) -> Filmer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _open(self, sim) -> None:
        import imageio.v2 as imageio  # only a video needs it (and its ffmpeg)

        if self.seconds is not None:
            draw_floor_to(sim.model, filmed_floor_half_size(self.seconds + 1.0))
        fit_offscreen(sim.model, self.width, self.height)
        try:
            self._renderer = mujoco.Renderer(sim.model, self.height, self.width)
        except mujoco.FatalError as exc:
            raise RuntimeError(f"MuJoCo cannot render ({exc}); set MUJOCO_GL=egl before "
                               "mujoco is first imported (import conro_mj first)") from exc
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.azimuth, self._camera.elevation = 135.0, -25.0
        if self.distance is None:  # the whole robot in view, as it stands at the start
            self.distance = framing(sim, self._camera.azimuth, self._camera.elevation,
                                    self.width / self.height)[1]
        try:
            self._writer = imageio.get_writer(self._out.tmp, fps=self.fps, codec="libx264",
                                              macro_block_size=2, ffmpeg_log_level="quiet")
        except OSError as exc:
            raise self._out.failed(exc) from None

    def describe(self, title: str, roles: dict[int, str] | None = None) -> None:
        """What the frames from now on say the robot is (`title`, e.g. "quadruped (catalog
        gait)") and each module's role (module ID -> role; unnamed modules show their ID)."""
        self.title, self.roles = title, dict(roles or {})

    def mark(self, t: float, text: str) -> None:
        """An event at run time `t` (s), shown in the caption for EVENT_SHOWN_S."""
        self.events.append((t, text))

    def on_gait(self, walked) -> None:
        """pipeline.walk's `on_gait` hook: caption the film with what was identified."""
        self.describe(gait_title(walked.identification.match, walked.gait_source),
                      walked.mapping)

    def on_control(self, sim, t: float, targets=None, links=None) -> None:
        """Render a frame whenever another 1/fps of gait time `t` (s) has passed."""
        if t + _EPS >= self._next:
            self.frame(sim, t)
            while self._next <= t + _EPS:
                self._next += 1.0 / self.fps

    def caption(self, t: float | None) -> list[str]:
        """The lines a frame at run time `t` shows top left: the time, the title, and the
        events of the last EVENT_SHOWN_S (the latest last)."""
        lines = [] if t is None else [f"t = {t:.2f} s"]
        lines += [self.title] if self.title else []
        if t is not None:
            lines += [f"{at:.2f} s: {text}" for at, text in self.events
                      if t - EVENT_SHOWN_S < at <= t + _EPS]
        return lines

    def frame(self, sim, t: float | None = None) -> None:
        """Render the current state, the camera looking at the robot's centre of mass (and
        labelled, if asked, as at run time `t`)."""
        if self._renderer is None:
            self._open(sim)
        self._camera.lookat[:] = sim.com()
        self._camera.distance = self.distance
        self._renderer.update_scene(sim.data, self._camera)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        image = self._renderer.render()
        if self.labels:
            image = annotate.draw(image, self.caption(t), self.tags(sim))
        try:
            self._writer.append_data(image)
        except (OSError, RuntimeError) as exc:  # ffmpeg could not write (disk full): stop
            self._abandon()
            raise self._out.failed(exc) from None
        self.frames += 1

    def tags(self, sim) -> list[annotate.Tag]:
        """Each module's "ID: role" (or ID) at its body's centre in the last rendered view."""
        return _module_tags(sim, self._renderer.scene, self.width, self.height, self.roles)

    def _abandon(self) -> None:
        """Stop the writer after a failed write, whatever else it reports."""
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except (OSError, RuntimeError):
            pass

    def close(self) -> Path:
        """Finish the file, move it onto `path` and free the renderer; returns the path. A
        second call does nothing; a film without frames leaves no file.

        Raises:
            WriteError: the video could not be finished (disk full); nothing is at `path`.
        """
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._writer is None:
            self._out.discard()
            return self.path
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except (OSError, RuntimeError) as exc:
            raise self._out.failed(exc) from None
        try:  # imageio does not check how ffmpeg ended: read the film back
            written = frames_in(self._out.tmp)
        except RuntimeError:
            written = 0
        if written != self.frames:
            raise self._out.failed(RuntimeError(
                f"ffmpeg wrote {written} of {self.frames} frames (is the disk full?)"))
        return self._out.commit()


def _module_tags(sim, scene, width: int, height: int, roles: dict[int, str]
                 ) -> list[annotate.Tag]:
    """Each module's "ID: role" (just the ID without a role) at its body's centre, in pixels
    of a frame of `scene`."""
    ids = sorted(sim.robot.modules)
    points = np.array([sim.data.xpos[sim.robot.modules[m].body["body"]] for m in ids])
    pixels = annotate.project(scene, points, width, height)
    return [annotate.Tag(x, y, f"{m}: {roles[m]}" if m in roles else str(m))
            for (x, y), m in zip(pixels, ids, strict=True)]


def gait_title(identified: str | None, source: str | None) -> str:
    """A caption's name for the robot walked: the catalog entry and the gait's source."""
    name = identified or "unknown shape"
    return f"{name} ({source} gait)" if source else f"{name} (no gait)"


_DONE = {"dock": "latched", "merge": "latched", "undock": "latch opened", "kill": "power cut"}


class ScenarioFilm:
    """Films a scenario run (runs/reconfigure.Run): its `on_control(run, t)` hook renders
    through a `Filmer`, captions each frame with the gait in effect and marks each event
    when it happens, when the host hears of it and when it re-identified the robot. Like a
    recording it may show the simulator's truth (when a latch really opened) beside what
    the host knew; nothing here feeds back into the run."""

    def __init__(self, film: Filmer):
        self.film = film
        self._marked: set[tuple[int, str]] = set()

    def on_control(self, run, t: float) -> None:
        r = run.running
        if r is not None:
            self.film.describe(gait_title(r.identified, r.source), r.mapping)
        elif run.docking is not None:
            self.film.describe("docking (gait paused)", self.film.roles)
        for k, out in enumerate(run.outcomes):
            what = f"{out.kind} m{out.module}"
            done = _DONE.get(out.kind, "done")
            for field_, text in (("done_s", f"{what}: {done}"),
                                 ("detected_s", f"{what}: the host heard of it"),
                                 ("rediscovered_s", f"{what}: rediscovered, "
                                  + gait_title(out.identified, out.gait_source))):
                at = getattr(out, field_)
                if at is not None and (k, field_) not in self._marked and at <= t + _EPS:
                    self._marked.add((k, field_))
                    self.film.mark(at, text)
        self.film.on_control(run.sim, t)


def frames_in(path: str | Path) -> int:
    """How many frames a video file holds, read back by ffmpeg (RuntimeError if it cannot
    read it): the check that ffmpeg, which imageio does not watch, wrote the whole film."""
    import imageio_ffmpeg

    return imageio_ffmpeg.count_frames_and_secs(str(path))[0]


def render_video(source: Assembly, path: str | Path, seconds: float, *, fps: int = 30,
                 width: int = 640, height: int = 480, catalog=None, shadows: bool = False,
                 progress: bool = False, **walk_options) -> tuple[pipeline.Walked, Path]:
    """Walk an Assembly and film it. A finished `Walked` cannot be filmed (its states are
    gone): pass video= to record.record_walk to film a recorded run.

    Args:
        source: the robot to walk.
        path: the .mp4 to write.
        seconds: gait time (s).
        fps, width, height, shadows: as for `Filmer`.
        catalog: the catalog to identify against (None: the built-in one).
        progress: show a progress bar on stderr.
        **walk_options: go to pipeline.walk (seed, gait_source, friction, ...).

    Returns:
        (the Walked result, the video's path).

    Raises:
        TypeError: `source` is not an Assembly.
    """
    if not isinstance(source, Assembly):
        raise TypeError("render_video needs an Assembly; to film a run while recording it, "
                        "use record_walk(..., video=path)")
    with Filmer(path, fps, width, height, shadows=shadows, seconds=seconds) as film:
        walked = pipeline.walk(source, seconds, catalog, on_control=film.on_control,
                               on_gait=film.on_gait, progress=progress, **walk_options)
        if film.frames == 0:
            film.frame(walked.sensed.sim)
    return walked, Path(path)
