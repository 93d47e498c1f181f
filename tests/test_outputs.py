"""Output paths are checked before any run (one `error:` line, exit 2, nothing written);
progress bars appear only on a terminal; a filmed floor the robot cannot leave."""

import mujoco
import pytest

from conro_mj import cli, progress
from conro_mj.runs import pipeline, record
from tests.readme import README


@pytest.fixture
def no_run(monkeypatch):
    """Fail the test if anything gets simulated: the path check must come first."""
    def ran(*a, **k):
        raise AssertionError("the run started before the output path was checked")

    monkeypatch.setattr(pipeline, "sense", ran)


def _one_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def test_record_into_a_directory_or_an_unwritable_place(tmp_path, capsys, no_run):
    assert cli.main(["walk", "snake6", "--record", str(tmp_path)]) == 2
    assert "is a directory" in _one_error(capsys)
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert cli.main(["walk", "snake6", "--record", str(afile / "run.rrd")]) == 2
    assert "is a file, not a folder" in _one_error(capsys)
    assert cli.main(["walk", "snake6", "--record", "/proc/conro/run.rrd"]) == 2
    assert "cannot write in /proc" in _one_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.parametrize("video, why", [("clip.txt", "must end in .mp4"),
                                        ("sub", "is a directory"),
                                        ("/proc/conro/clip.mp4", "cannot write in /proc")])
def test_bad_video_path_fails_before_the_walk(tmp_path, capsys, no_run, video, why):
    (tmp_path / "sub.mp4").mkdir()
    target = str(tmp_path / "sub.mp4") if video == "sub" else (
        video if video.startswith("/") else str(tmp_path / video))
    rrd = tmp_path / "run.rrd"
    assert cli.main(["walk", "snake6", "--record", str(rrd), "--video", target]) == 2
    assert why in _one_error(capsys)
    assert not rrd.exists()
    assert cli.main(["walk", "snake6", "--no-record", "--video", target]) == 2
    assert why in _one_error(capsys)


def test_assemble_and_sweep_outputs_are_checked_first(tmp_path, capsys):
    assert cli.main(["assemble", "quadruped", "--out", str(tmp_path)]) == 2
    assert "is a directory" in _one_error(capsys)
    assert list(tmp_path.iterdir()) == []
    spec = tmp_path / "spec.json"
    spec.write_text('{"robots": ["snake6"], "seconds": 0.1}')
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path)]) == 2
    assert "is a directory" in _one_error(capsys)


def test_no_progress_bars_when_stderr_is_not_a_terminal(tmp_path, capsys):
    assert cli.main(["enumerate", "--max-modules", "3"]) == 0
    assert capsys.readouterr().err == ""
    spec = tmp_path / "spec.json"
    spec.write_text('{"robots": ["snake6"], "seconds": 0.1, "settle_s": 0.1}')
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "r.csv"),
                     "--workers", "1"]) == 0
    assert capsys.readouterr().err == ""
    assert cli.main(["walk", "snake6", "--seconds", "0.1", "--no-record"]) == 0
    assert capsys.readouterr().err == ""


def test_bars_on_a_terminal_including_the_video(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(progress, "on_terminal", lambda: True)
    assert cli.main(["enumerate", "--max-modules", "2"]) == 0
    assert "100%" in capsys.readouterr().err  # enumerate draws its stage bars
    clip = tmp_path / "c.mp4"
    assert cli.main(["walk", "snake6", "--seconds", "0.1", "--no-record",
                     "--video", str(clip)]) == 0
    assert "walking snake6" in capsys.readouterr().err
    assert clip.stat().st_size > 0


def test_the_filmed_floor_is_wider_than_any_run_can_reach(tmp_path):
    fastest = max(float(r["speed_mps"]) for r in README.values())
    assert record.MAX_PLAUSIBLE_SPEED >= 2 * fastest
    for seconds in (1.0, 20.0, 300.0):
        half = record.filmed_floor_half_size(seconds)
        assert half >= record.MAX_PLAUSIBLE_SPEED * seconds + 1.0
    from conro_mj.robot import shapes

    walked, _ = record.render_video(shapes.snake(3), tmp_path / "d.mp4", 0.1, width=32,
                                    height=24)
    model = walked.sensed.robot.model
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert model.geom_size[floor, 0] >= 5.0  # never smaller than the 10 m model floor
    f = record.Filmer(tmp_path / "e.mp4", width=32, height=24, seconds=100.0)
    f.frame(walked.sensed.sim)
    f.close()
    assert walked.sensed.robot.model.geom_size[floor, 0] >= 100.0


def test_walk_plot_draws_the_path_and_refuses_other_formats(tmp_path, capsys):
    png = tmp_path / "walk.png"
    assert cli.main(["walk", "quadruped", "--seconds", "2", "--no-record", "--plot",
                     str(png)]) == 0
    assert f"plot: {png}" in capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    assert cli.main(["walk", "quadruped", "--no-record", "--plot", str(tmp_path / "w.gif")]) == 2
    assert "--plot" in capsys.readouterr().err and not (tmp_path / "w.gif").exists()
    assert cli.main(["walk", "quadruped", "--no-record", "--plot", ""]) == 2  # not ignored
    assert "--plot" in capsys.readouterr().err


def test_a_far_goal_is_drawn_on_a_grid_for_its_extent(tmp_path, caplog):
    """A goal 100 m off: about ten grid lines a side, not one per 0.1 m (thousands of ticks,
    matplotlib's warnings and minutes of drawing)."""
    import logging

    from conro_mj.robot import shapes
    from conro_mj.runs import plots

    walk = pipeline.walk(shapes.snake(3), seconds=0.2, settle_s=0.1).walk
    with caplog.at_level(logging.WARNING):
        out = plots.walk_figure(walk, tmp_path / "far.png", goal=(100.0, 0.0))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [r for r in caplog.records if "MAXTICKS" in r.getMessage()]
