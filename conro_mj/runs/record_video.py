"""MuJoCo videos of a run: a tracking camera rendered with mujoco.Renderer (EGL), written as
H.264 mp4 (imageio-ffmpeg). `Filmer` is a control hook, like record.Recorder; `render_video`
walks an Assembly and films it. Nothing of rerun here.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from conro_mj.paths import Staged
from conro_mj.robot import module as mod
from conro_mj.robot.assembly import Assembly
from conro_mj.runs import pipeline

__all__ = ["FLOOR_MARGIN", "MAX_PLAUSIBLE_SPEED", "Filmer", "filmed_floor_half_size",
           "render_video"]

# The fastest a Conro robot can plausibly travel, for sizing the filmed floor: 2.5x the
# fastest catalog gait (loop8, 0.39 m/s at any tested friction). Not physics: the floor
# plane collides everywhere; only its drawn part is finite.
MAX_PLAUSIBLE_SPEED = 1.0  # m/s
FLOOR_MARGIN = 2.0  # m of drawn floor beyond the farthest point the robot can reach
_EPS = 1e-9  # s: two gait times closer than this are the same instant


def filmed_floor_half_size(seconds: float, current: float = 0.0) -> float:
    """Half-width (m) of a drawn floor the robot cannot leave in `seconds` (it starts at the
    origin), never smaller than `current`."""
    return max(current, FLOOR_MARGIN + MAX_PLAUSIBLE_SPEED * max(0.0, seconds))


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

    Raises:
        ValueError: an odd or too small frame size, or fps not positive.
    """

    def __init__(self, path: str | Path, fps: int = 30, width: int = 640, height: int = 480,
                 distance: float | None = None, shadows: bool = False,
                 seconds: float | None = None):
        if width % 2 or height % 2 or width < 16 or height < 16:
            raise ValueError(f"video size {width}x{height}: both must be even and >= 16")
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.path = Path(path)
        self._out = Staged(self.path, "the video")  # renamed onto path when closed
        self.fps, self.width, self.height, self.distance = fps, width, height, distance
        self.shadows = shadows
        self.seconds = seconds
        self.frames = 0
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
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.azimuth, self._camera.elevation = 135.0, -25.0
        if self.distance is None:  # frame the whole robot: 1.8 x its size, at least 0.5 m
            centres = np.array([sim.data.xpos[h.body["body"]] for h in sim.robot.modules.values()])
            size = float(np.ptp(centres, axis=0).max()) + mod.LENGTH
            self.distance = max(0.5, 1.8 * size)
        try:
            self._writer = imageio.get_writer(self._out.tmp, fps=self.fps, codec="libx264",
                                              macro_block_size=2, ffmpeg_log_level="quiet")
        except OSError as exc:
            raise self._out.failed(exc) from None

    def on_control(self, sim, t: float, targets=None, links=None) -> None:
        """Render a frame whenever another 1/fps of gait time `t` (s) has passed."""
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
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        try:
            self._writer.append_data(self._renderer.render())
        except (OSError, RuntimeError) as exc:  # ffmpeg could not write (disk full): stop
            self._abandon()
            raise self._out.failed(exc) from None
        self.frames += 1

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
                               progress=progress, **walk_options)
        if film.frames == 0:
            film.frame(walked.sensed.sim)
    return walked, Path(path)
