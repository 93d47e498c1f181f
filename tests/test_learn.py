"""`conro-mj learn`: a synthesized gait tuned and written as a catalog entry the shape is then
identified as; `conro-mj tune` on the command line."""

import json
import shutil
from pathlib import Path

import pytest

from conro_mj import cli
from conro_mj.control import catalog as cat
from conro_mj.robot import shapes
from conro_mj.runs import pipeline

TUNED_SNAKE6 = Path(__file__).resolve().parent / "data" / "snake6_tuned_gait.json"


@pytest.fixture()
def catalog_dir(tmp_path):
    d = tmp_path / "catalog"
    shutil.copytree(cat.CATALOG_DIR, d)
    return d


def test_learn_writes_an_entry_that_identifies_the_shape(tmp_path, catalog_dir, capsys):
    plan = tmp_path / "snake4.json"
    shapes.snake(4, ids=[11, 5, 8, 2]).save(plan)
    code = cli.main(["learn", str(plan), "--name", "snake4", "--evals", "3", "--seconds",
                     "1", "--seeds", "1", "--catalog", str(catalog_dir), "--json",
                     "--workers", "2"])
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert info["gait_source"] == "synthesized" and info["evaluations"] == 3
    entry = json.loads((catalog_dir / "snake4.json").read_text())
    assert sorted(entry["roles"]) == ["11", "2", "5", "8"]
    assert not any(r.isdigit() for r in entry["roles"].values())  # structural names
    catalog = cat.load_catalog(catalog_dir)
    # the same shape with other IDs and the host at the other end is now known
    other = shapes.snake(4, ids=[3, 4, 6, 7], host=(7, 2))
    who = pipeline.identify(other, catalog)
    assert who.match == "snake4"
    assert info["written"] == str(catalog_dir / "snake4.json")


@pytest.mark.parametrize("args, fragment", [
    (["quadruped", "--name", "quad2"], "already in the catalog as 'quadruped'"),
    (["snake6", "--name", "Bad Name"], "--name must be"),
    (["snake6", "--name", "hexapod"], "already has an entry named 'hexapod'"),
])
def test_learn_refuses(args, fragment, catalog_dir, capsys):
    code = cli.main(["learn", *args, "--evals", "1", "--catalog", str(catalog_dir)])
    assert code == 2
    assert fragment in capsys.readouterr().err
    assert sorted(p.name for p in catalog_dir.glob("*.json")) == sorted(
        p.name for p in cat.CATALOG_DIR.glob("*.json"))


def test_learn_refuses_a_scene_of_two_robots_before_tuning(tmp_path, catalog_dir, capsys):
    plan = tmp_path / "two.json"
    plan.write_text(json.dumps({"modules": [{"id": 1}, {"id": 2}, {"id": 3}],
                                "docks": [{"active": 1, "passive": 2, "port": 3}],
                                "host": {"module": 1, "port": 2}}))
    code = cli.main(["learn", str(plan), "--name", "two", "--evals", "1",
                     "--catalog", str(catalog_dir)])
    assert code == 2
    err = capsys.readouterr().err
    assert "2 separate robots" in err and "modules 3 are not docked to module 1" in err
    assert not (catalog_dir / "two.json").exists()


@pytest.mark.parametrize("command", [["tune"], ["learn", "--name", "nohost"]])
def test_tune_and_learn_refuse_a_robot_without_a_host_cable(command, tmp_path, catalog_dir,
                                                           capsys):
    plan = tmp_path / "nohost.json"
    shapes.snake(3).save(plan)
    raw = json.loads(plan.read_text())
    del raw["host"]
    plan.write_text(json.dumps(raw))
    code = cli.main([command[0], str(plan), *command[1:], "--evals", "1",
                     "--catalog", str(catalog_dir)])
    assert code == 2
    assert "no host cable" in capsys.readouterr().err
    assert not (catalog_dir / "nohost.json").exists()


def test_tune_write_needs_a_catalog_shape(tmp_path, catalog_dir, capsys):
    plan = tmp_path / "snake4.json"
    shapes.snake(4).save(plan)
    code = cli.main(["tune", str(plan), "--evals", "1", "--write", "--catalog",
                     str(catalog_dir)])
    assert code == 2
    assert "conro-mj learn" in capsys.readouterr().err


def test_tune_command_writes_the_catalog_file(catalog_dir, capsys):
    before = json.loads((catalog_dir / "snake6.json").read_text())
    code = cli.main(["tune", "snake6", "--evals", "2", "--seconds", "1", "--seeds", "1",
                     "--catalog", str(catalog_dir), "--write", "--json"])
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert info["evaluations"] == 2
    after = json.loads((catalog_dir / "snake6.json").read_text())
    assert after["gait"] == info["gait"]
    assert after["assembly"] == before["assembly"] and after["roles"] == before["roles"]
    cat.load_catalog(catalog_dir)  # still a valid catalog


def test_tune_command_takes_an_objective(catalog_dir, capsys):
    # snake6 with its former tuned gait, which drifts off its heading (the pitch wave of
    # its catalog entry goes straight on, displacement and distance alike)
    entry = json.loads((catalog_dir / "snake6.json").read_text())
    entry["gait"] = json.loads(TUNED_SNAKE6.read_text())
    (catalog_dir / "snake6.json").write_text(json.dumps(entry))
    code = cli.main(["tune", "snake6", "--evals", "1", "--seconds", "1", "--seeds", "1",
                     "--catalog", str(catalog_dir), "--objective", "displacement", "--json"])
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert info["objective"] == "displacement"
    # one start, no tipping or tilt in 1 s: the score is the displacement
    assert info["score"] == pytest.approx(info["displacements_m"][0], abs=1e-3)
    assert info["displacements_m"][0] > info["distances_m"][0]
    assert cli.main(["tune", "snake6", "--objective", "speed"]) == 2
    assert "--objective" in capsys.readouterr().err
