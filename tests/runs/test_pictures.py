"""Pictures and films: labels land where MuJoCo draws the things they name, the whole robot is
framed whatever its size, the scene has a sky and a module-scale floor grid, and films carry
the time, what was identified, the roles and the run's events."""

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from conro_mj.robot import shapes
from conro_mj.runs import annotate, pipeline, reconfigure
from conro_mj.runs.record_video import (
    EVENT_SHOWN_S,
    Filmer,
    ScenarioFilm,
    framing,
    gait_title,
    picture,
)

ROOT = Path(__file__).resolve().parents[2]
W, H = 320, 200


def _ball_scene(at):
    xml = f"""<mujoco><visual><global offwidth="{W}" offheight="{H}"/></visual><worldbody>
      <geom type="sphere" size=".02" pos="{at[0]} {at[1]} {at[2]}" rgba="1 0 0 1"/>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("at", [(0, 0, 0), (0.15, -0.1, 0.05), (-0.2, 0.12, -0.03)])
def test_a_projected_point_is_where_the_renderer_draws_it(at):
    model, data = _ball_scene(at)
    cam = mujoco.MjvCamera()
    cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = (0, 0, 0), 0.8, 120, -28
    with mujoco.Renderer(model, H, W) as r:
        r.update_scene(data, cam)
        image = r.render()
        (x, y), = annotate.project(r.scene, np.array([at]), W, H)
    ys, xs = np.nonzero(image[..., 0] > 100)
    assert len(xs) > 10
    assert abs(x - xs.mean()) < 1.5 and abs(y - ys.mean()) < 1.5


def test_points_behind_the_camera_have_no_pixel():
    model, data = _ball_scene((0, 0, 0))
    cam = mujoco.MjvCamera()
    cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = (0, 0, 0), 0.5, 90, -20
    with mujoco.Renderer(model, H, W) as r:
        r.update_scene(data, cam)
        behind = r.scene.camera[0].pos + 0.3 * (r.scene.camera[0].pos - np.zeros(3))
        px = annotate.project(r.scene, np.array([behind, [0, 0, 0]]), W, H)
    assert np.isnan(px[0]).all() and np.isfinite(px[1]).all()


def test_draw_writes_the_caption_and_tags_and_skips_tags_off_the_frame():
    frame = np.full((H, W, 3), 90, dtype=np.uint8)
    out = annotate.draw(frame, ["t = 1.00 s"], [annotate.Tag(250, 150, "7: head"),
                                                annotate.Tag(-5, 10, "off"),
                                                annotate.Tag(float("nan"), 10, "nan")])
    assert out.shape == frame.shape and out.dtype == np.uint8
    assert (frame == 90).all()  # the input is left alone
    assert (out[:30, :90] != 90).any() and (out[140:160, 220:280] != 90).any()
    assert (out[60:120, :200] == 90).all()  # nothing drawn elsewhere
    assert (annotate.draw(frame) == frame).all()


def test_a_tag_that_would_cover_another_is_cut_to_its_id_or_left_out():
    frame = np.full((H, W, 3), 90, dtype=np.uint8)
    first = annotate.Tag(100, 100, "1: a_long_role_name")
    alone = annotate.draw(frame, tags=[first])
    # on top of the first: even its ID would cover it, so it is left out
    assert (annotate.draw(frame, tags=[first, annotate.Tag(104, 100, "2: other")]) == alone).all()
    # beside the first, close enough for the whole tag to cover it but not its ID
    near = annotate.Tag(180, 100, "3: another_long_role")
    cut = annotate.draw(frame, tags=[first, near])
    assert (cut == annotate.draw(frame, tags=[first, annotate.Tag(180, 100, "3")])).all()
    assert (cut != alone).any()


@pytest.fixture(scope="module", params=["quadruped", "snake8", "loop6"])
def settled(request):
    return pipeline.sense(shapes.builder_or_file(request.param), 0.5)


def test_the_whole_robot_is_framed_and_fills_the_picture(settled):
    sim = settled.sim
    vis = sim.model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, W), max(vis.offheight, H)
    cam = mujoco.MjvCamera()
    cam.lookat[:], cam.distance = framing(sim, 120.0, -28.0, W / H)
    cam.azimuth, cam.elevation = 120.0, -28.0
    floor = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    with mujoco.Renderer(sim.model, H, W) as r:
        r.enable_segmentation_rendering()
        r.update_scene(sim.data, cam)
        seg = r.render()[..., 0]
    ys, xs = np.nonzero((seg >= 0) & (seg != floor))
    assert xs.min() > 2 and ys.min() > 2 and xs.max() < W - 3 and ys.max() < H - 3
    assert max(np.ptp(xs) / W, np.ptp(ys) / H) > 0.55  # not a speck in the middle


def test_the_scene_has_a_sky_and_a_floor_grid_of_a_tenth_of_a_metre(settled):
    m = settled.sim.model
    assert mujoco.mjtTexture.mjTEXTURE_SKYBOX in set(m.tex_type)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    mat = m.geom_matid[floor]
    assert m.mat_texuniform[mat]
    # the builtin checker is 2 x 2 squares per texture: its square is 1 / (2 x repeats/m)
    assert 1 / (2 * m.mat_texrepeat[mat]) == pytest.approx([0.1, 0.1])
    assert any(m.light_castshadow)


def test_a_picture_above_the_horizon_is_sky_not_black(settled):
    image = picture(settled.sim, W, H, elevation=-5.0)
    top = image[:10].reshape(-1, 3).astype(int)
    assert top.mean() > 150 and (top[:, 2] >= top[:, 0]).all()  # bright, blue-ish


def test_picture_labels_each_module_with_its_role(settled):
    sim = settled.sim
    roles = {m: f"r{m}" for m in sim.robot.modules}
    plain = picture(sim, W, H, shadows=False)
    labelled = picture(sim, W, H, shadows=False, caption=["x"], roles=roles)
    assert plain.shape == labelled.shape == (H, W, 3)
    assert (plain != labelled).any(axis=2).mean() > 0.01


class _Film:
    def __init__(self):
        self.calls = []
        self.roles = {}

    def describe(self, title, roles=None):
        self.calls.append(("describe", title))

    def mark(self, t, text):
        self.calls.append(("mark", t, text))

    def on_control(self, sim, t):
        self.calls.append(("frame", t))


class _Run:
    sim = None
    running = None
    docking = None

    def __init__(self):
        self.outcomes = [reconfigure.EventOutcome(2.0, "undock", 9)]


def test_a_scenario_film_marks_each_event_once_when_it_happens():
    film, run = _Film(), _Run()
    shot = ScenarioFilm(film)
    out = run.outcomes[0]
    shot.on_control(run, 1.0)
    assert [c[0] for c in film.calls] == ["frame"]
    out.done_s, out.detected_s = 2.02, 2.5
    shot.on_control(run, 2.1)  # the latch opened; the host has not heard yet
    shot.on_control(run, 2.6)
    shot.on_control(run, 2.7)
    marks = [c for c in film.calls if c[0] == "mark"]
    assert marks == [("mark", 2.02, "undock m9: latch opened"),
                     ("mark", 2.5, "undock m9: the host heard of it")]
    out.rediscovered_s, out.identified, out.gait_source = 2.8, "tripod", "catalog"
    shot.on_control(run, 3.0)
    assert film.calls[-2] == ("mark", 2.8, "undock m9: rediscovered, tripod (catalog gait)")


def test_a_film_caption_shows_the_time_the_title_and_recent_events(tmp_path):
    film = Filmer(tmp_path / "x.mp4")
    film.describe(gait_title("quadruped", "catalog"), {1: "spine"})
    film.mark(2.0, "undock m9: latch opened")
    assert film.caption(1.0) == ["t = 1.00 s", "quadruped (catalog gait)"]
    assert film.caption(2.5)[-1] == "2.00 s: undock m9: latch opened"
    assert len(film.caption(2.0 + EVENT_SHOWN_S + 0.1)) == 2
    assert gait_title(None, "synthesized") == "unknown shape (synthesized gait)"
    film.close()
    assert not (tmp_path / "x.mp4").exists()  # no frames, no file


def test_walk_tells_on_gait_what_it_identified_before_the_gait_runs():
    seen = []

    def on_gait(w):
        seen.append((w.identification.match, w.gait_source, dict(w.mapping), w.walk))

    def on_control(sim, t, targets, links):
        seen.append(t)

    walked = pipeline.walk(shapes.snake(3), 0.1, settle_s=0.2, on_gait=on_gait,
                           on_control=on_control)
    assert seen[0] == (walked.identification.match, walked.gait_source, walked.mapping, None)
    assert all(isinstance(t, float) for t in seen[1:]) and len(seen) > 2


def test_render_picture_writes_a_framed_labelled_still(tmp_path):
    out = tmp_path / "s.png"
    run = subprocess.run([sys.executable, str(ROOT / "scripts/render_picture.py"), "snake6",
                          str(out), "--at", "0.2", "--size", "160x100", "--label", "--roles"],
                         capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    import imageio.v3 as iio

    assert iio.imread(out).shape == (100, 160, 3)
    bad = subprocess.run([sys.executable, str(ROOT / "scripts/render_picture.py"), "snake6",
                          str(tmp_path / "b.png"), "--size", "big"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "WIDTHxHEIGHT" in bad.stderr
    assert not (tmp_path / "b.png").exists()


@pytest.mark.parametrize("robot, out, says", [
    ("snake6", "p.jpg", "must end in .png"),
    ("missing.json", "p.png", "cannot read"),
    ("snake6 --at -1", "p.png", "between 0 and 600"),
])
def test_render_picture_refuses_bad_input_in_one_line(tmp_path, robot, out, says):
    words = robot.split()
    run = subprocess.run([sys.executable, str(ROOT / "scripts/render_picture.py"), words[0],
                          str(tmp_path / out), *words[1:]], capture_output=True, text=True,
                         cwd=tmp_path)
    assert run.returncode == 2 and says in run.stderr and "Traceback" not in run.stderr
    assert not list(tmp_path.iterdir())
