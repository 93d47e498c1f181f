"""The atlas: every straight-buildable tree of N modules walks its synthesized gait on Ray."""

import csv
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from conro_mj import cli
from conro_mj.control import steering
from conro_mj.errors import InputError
from conro_mj.robot import shapes
from conro_mj.robot.assembly import from_dict
from conro_mj.runs import atlas
from conro_mj.topology import enumerate as en
from conro_mj.topology.enumerate import from_configuration
from conro_mj.topology.identification import canonical_key

ROOT = Path(__file__).resolve().parents[2]


def test_shapes_of_three_modules_are_the_twelve_trees():
    shapes = atlas.shapes_of(3)
    assert len(shapes) == en.count_configurations(3, buildable=True)["straight_buildable"]["3"]
    assert len(shapes) == 12


def test_a_tiny_atlas_is_the_same_table_with_1_and_2_workers():
    tables = [atlas.atlas(3, seconds=1.0, settle_s=0.3, workers=w, limit=6) for w in (1, 2)]
    (rows, info), (rows2, _) = tables
    assert rows == rows2
    assert [r["index"] for r in rows] == list(range(6))
    assert all(r["error"] == "" and r["modules"] == 3 for r in rows)
    assert len({r["key"] for r in rows}) == 6
    assert all(r["robot_length_m"] > 0.1 for r in rows)  # at least one module long
    assert info["shapes"] == 6


def _row(assembly, seconds=20.0):
    return atlas.run_shape(atlas.ShapeTask(0, "k", assembly.to_json(), seconds, 1.0))


def test_hand_picked_shapes_move_or_not_as_a_roboticist_expects():
    """Expectations written by hand, each measured once (mujoco 4.1.0, numpy 2.4.6) with a
    wide margin: a five-module snake crawls (3.2 of its lengths in 20 s); a T whose two side
    modules lie across one cube's side ports has no spine to push it (0.1 lengths); the
    same snake laid on its back still travels (3.3 lengths) but is tipped, so it did not
    move in the atlas's sense; the cost of transport is only for a shape that moved."""
    snake = _row(shapes.snake(5))
    assert snake["moved"] and snake["displacement_m"] >= 2 * snake["robot_length_m"]
    assert snake["cost_of_transport"] is not None and math.isfinite(snake["cost_of_transport"])
    tee = _row(from_dict({"modules": [{"id": 1}, {"id": 2}, {"id": 3}],
                          "docks": [{"active": 2, "passive": 1, "port": 2},
                                    {"active": 3, "passive": 1, "port": 4}],
                          "host": {"module": 1, "port": 3}}))
    assert not tee["moved"] and tee["displacement_m"] < 0.5 * tee["robot_length_m"]
    assert tee["cost_of_transport"] is None
    back = _row(dataclasses.replace(shapes.snake(5), euler_deg=(180.0, 0.0, 0.0)))
    assert back["tipped"] and not back["moved"]
    assert back["displacement_m"] >= back["robot_length_m"]  # far, but on its back
    assert all(r["physical"] for r in (snake, tee, back))


def test_the_three_module_atlas_counts_as_measured():
    """12 trees of 3 modules, 20 s each: 7 moved, none tipped (measured once, 2026-12-18,
    mujoco 4.1.0, numpy 2.4.6, the synthesis defaults of that day; a change of physics,
    synthesis or the atlas's rule shows here)."""
    rows, info = atlas.atlas(3, 20.0, workers=0)
    assert (info["shapes"], info["moved"], info["tipped"], info["failed"]) == (12, 7, 0, 0)


def test_atlas_command_json_and_csv(tmp_path, capsys):
    out = tmp_path / "atlas.csv"
    code = cli.main(["atlas", "--modules", "2", "--seconds", "0.5", "--json", "--out",
                     str(out), "--workers", "2"])
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert set(info) >= {"modules", "shapes", "moved", "fraction", "tipped", "wall_s"}
    assert info["modules"] == 2 and info["shapes"] == 3
    assert out.read_text().splitlines()[0].split(",") == list(atlas.COLUMNS)
    assert len(out.read_text().splitlines()) == 1 + 3


def test_atlas_tuning_scores_what_the_atlas_counts(monkeypatch):
    from conro_mj.runs import tune

    seen = []
    real = tune.tune

    def spy(target, **kw):
        seen.append(kw)
        return real(target, **kw)

    monkeypatch.setattr(tune, "tune", spy)
    monkeypatch.setattr(atlas, "TUNE_SECONDS", 1.0)
    config = atlas.shapes_of(3)[0]
    task = atlas.ShapeTask(0, "k", en.from_configuration(config).to_json(), 1.0, 0.3, 2, 0)
    row = atlas.run_shape(task)
    assert seen[0]["objective"] == "displacement" and seen[0]["evals"] == 2
    assert row["tuned_evals"] == 2 and row["error"] == ""


@pytest.mark.parametrize("kw", [{"n": 0}, {"n": 3, "seconds": -1.0}, {"n": 3, "limit": 0},
                                {"n": 3, "limit": -1}])
def test_bad_atlas_arguments_are_refused(kw):
    with pytest.raises(InputError):
        atlas.atlas(kw["n"], seconds=kw.get("seconds", 1.0), limit=kw.get("limit"))


@pytest.mark.parametrize("args, fragment", [
    (["--out", "{tmp}"], "is a directory"),
    (["--out", "{tmp}/file.txt/atlas.csv"], "is a file, not a folder"),
    (["--limit", "-1"], "--limit must be a positive integer"),
    (["--workers", "-1"], "must be a non-negative integer"),
    (["--sample", "0"], "--sample must be a positive integer"),
    (["--sample", "2", "--limit", "2"], "give one of them"),
])
def test_atlas_command_refuses_bad_options_before_running(args, fragment, tmp_path, capsys,
                                                          monkeypatch):
    (tmp_path / "file.txt").write_text("x")
    monkeypatch.setattr(atlas, "atlas", lambda *a, **k: pytest.fail("the atlas ran"))
    code = cli.main(["atlas", "--modules", "2", *[a.format(tmp=tmp_path) for a in args]])
    assert code == 2
    assert fragment in capsys.readouterr().err


def test_a_seeded_sample_keeps_its_enumeration_indices():
    rows, info = atlas.atlas(4, seconds=0.2, settle_s=0.1, workers=0, sample=3, sample_seed=5)
    again, _ = atlas.atlas(4, seconds=0.2, settle_s=0.1, workers=0, sample=3, sample_seed=5)
    indices = [r["index"] for r in rows]
    assert indices == sorted(indices) and len(set(indices)) == 3 and info["shapes"] == 3
    assert rows == again
    keys = [canonical_key(atlas.shapes_of(4)[i]) for i in indices]
    assert keys == [r["key"] for r in rows]
    assert atlas.pick(len(atlas.shapes_of(4)), 4, sample=3, sample_seed=5) == indices
    with pytest.raises(InputError, match="sample of 56"):
        atlas.atlas(4, seconds=0.2, sample=56)


def test_a_tree_that_circles_open_loop_moves_its_length_held_with_no_bench():
    """Five-module tree 30 circles under its synthesized gait (0.35 of its length in 20 s);
    held to its start heading on the side prior (`hold`, no bench run) it moves 2.0
    lengths (measured, mujoco 4.2.0). The row says which it was."""
    config = atlas.shapes_of(5)[30]
    task = atlas.ShapeTask(30, canonical_key(config), from_configuration(config).to_json(),
                           20.0, 1.0)
    loose = atlas.run_shape(task)
    held = atlas.run_shape(dataclasses.replace(task, hold_dps=steering.PRIOR_RATE_DPS))
    assert not loose["moved"] and loose["held"] is False
    assert held["moved"] and held["held"] is True
    assert held["displacement_m"] > 1.5 * held["robot_length_m"]
    assert loose["displacement_m"] < 0.6 * loose["robot_length_m"]


def test_a_held_atlas_says_so_in_its_rows_summary_and_line(tmp_path, capsys):
    out = tmp_path / "a.csv"
    assert cli.main(["atlas", "--modules", "3", "--limit", "2", "--hold", "--workers", "0",
                     "--seconds", "0.5", "--out", str(out)]) == 0
    assert "heading held (" in capsys.readouterr().out
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 2 and {r["held"] for r in rows} == {"True"}
    _, info = atlas.atlas(3, seconds=0.5, settle_s=0.1, workers=0, limit=1, hold=True)
    assert info["held"] is True


def test_the_synthesis_chooser_prints_one_row_per_setting():
    """scripts/choose_synthesis.py: the base and each tried value, counted as the atlas counts
    (two-module trees, a short run, in this process)."""
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "choose_synthesis.py"),
                        "--modules", "2", "--seconds", "0.2", "--workers", "0",
                        "--base", "period_s=0.5", "--try", "ref_phase=0.35,0.45"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = [line.split() for line in r.stdout.splitlines() if line.startswith(("(", "ref"))]
    assert [row[0] for row in rows] == ["(base)", "ref_phase=0.35", "ref_phase=0.45"]
    assert all(int(row[-4]) <= 3 for row in rows)  # moved, of the 3 two-module trees
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "choose_synthesis.py"),
                          "--try", "speed=1"], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "not a synthesis parameter" in bad.stderr
    big = subprocess.run([sys.executable, str(ROOT / "scripts" / "choose_synthesis.py"),
                          "--modules", "2", "--sample", "9"], capture_output=True, text=True,
                         timeout=60)
    assert big.returncode != 0 and big.stderr.strip() == (
        "error: an atlas sample of 9 shapes from 3 trees of 2 modules")


def test_the_atlas_plot_is_written_whole_and_refuses_other_formats(tmp_path, capsys):
    png = tmp_path / "atlas.png"
    code = cli.main(["atlas", "--modules", "2", "--seconds", "0.5", "--workers", "0",
                     "--plot", str(png), "--json"])
    assert code == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    assert [p.name for p in tmp_path.iterdir()] == ["atlas.png"]  # no temporary left
    capsys.readouterr()
    svg = tmp_path / "atlas.svg"
    assert cli.main(["atlas", "--modules", "2", "--seconds", "0.5", "--workers", "0",
                     "--plot", str(svg)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"plot: {svg}"  # as walk and sweep say
    assert cli.main(["atlas", "--modules", "2", "--plot", str(tmp_path / "a.jpg")]) == 2
    err = capsys.readouterr().err
    assert "--plot" in err and "must end in .png, .svg, .pdf" in err
