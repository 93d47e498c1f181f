"""The conro-mj command line and the main script: outputs and the error path."""

import json
import subprocess
import sys
from pathlib import Path

import mujoco

from conro_mj import cli
from conro_mj.robot import shapes

ROOT = Path(__file__).resolve().parent.parent


def test_assemble_writes_xml_that_compiles(tmp_path, capsys):
    shapes.quadruped().save(tmp_path / "q.json")
    out = tmp_path / "q" / "robot.xml"
    assert cli.main(["assemble", str(tmp_path / "q.json"), "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["modules"] == 6 and info["mass_kg"] == 0.69
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.nu == 12


def test_bad_file_prints_one_error_line_and_exits_2(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"modules": [{"id": 0}]}))
    r = subprocess.run([sys.executable, "-m", "conro_mj.cli", "assemble", str(bad),
                        "--out", str(tmp_path / "x.xml")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"error: {bad}: modules[0].id 0 is reserved for the host"]
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "x.xml").exists()


def test_a_placed_robot_is_built_where_placed_and_an_overlap_is_one_error_line(tmp_path,
                                                                            capsys):
    scene = {"modules": [{"id": m} for m in (1, 2, 3, 10, 11)],
             "docks": [{"active": 1, "passive": 2, "port": 3},
                       {"active": 2, "passive": 3, "port": 3},
                       {"active": 10, "passive": 11, "port": 3}],
             "host": {"module": 1, "port": 3},
             "place": [{"module": 10, "position": [0.05, 0.3], "heading_deg": 45}]}
    path, out = tmp_path / "scene.json", tmp_path / "scene.xml"
    path.write_text(json.dumps(scene))
    assert cli.main(["assemble", str(path), "--out", str(out)]) == 0
    assert "1 more robot of 2 modules placed or beside it" in capsys.readouterr().out
    scene["place"][0]["position"] = [0.05, 0.02]  # on the host's robot
    path.write_text(json.dumps(scene))
    r = subprocess.run([sys.executable, "-m", "conro_mj.cli", "assemble", str(path),
                        "--out", str(tmp_path / "x.xml")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "error: the robot of module 10 overlaps the robot of module 1 (see its place entry)"]
    assert not (tmp_path / "x.xml").exists()


def test_unknown_robot_name_exits_2(capsys):
    assert cli.main(["assemble", "octopus"]) == 2
    assert capsys.readouterr().err.startswith("error: 'octopus' is neither")


def test_discover_json_has_the_documented_keys(capsys):
    assert cli.main(["discover", "quadruped", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("order", "adjacency", "C1", "C2", "messages", "link_time_s", "complete",
                "differences"):
        assert key in out
    assert out["order"] == [0, 2, 7, 3, 9, 1, 5]
    assert out["adjacency"]["7"] == [None, 3, 2, 9]


def test_discover_bad_loss_is_an_input_error(capsys):
    assert cli.main(["discover", "quadruped", "--loss", "1.5"]) == 2
    assert "error: --loss must be in [0, 1)" in capsys.readouterr().err


def test_identify_json_one_line_per_file(tmp_path, capsys):
    shapes.quadruped().save(tmp_path / "q.json")
    shapes.snake(5).save(tmp_path / "s5.json")
    code = cli.main(["identify", str(tmp_path / "q.json"), str(tmp_path / "s5.json"), "--json"])
    assert code == 3  # one of them is unknown
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [x["file"] for x in lines] == [str(tmp_path / "q.json"), str(tmp_path / "s5.json")]
    q, s5 = lines
    assert set(q) >= {"file", "match", "mapping", "key", "nearest"}
    assert q["match"] == "quadruped" and q["mapping"]["2"] == "spine_rear"
    assert s5["match"] is None and s5["nearest"][0][0] in ("snake6", "snake8")
    assert isinstance(s5["key"], str) and s5["key"] != q["key"]


def test_enumerate_json_counts(capsys):
    assert cli.main(["enumerate", "--max-modules", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["counts"] == {"1": 1, "2": 3, "3": 12, "4": 55}
    assert out["straight_buildable"] == {"1": 1, "2": 3, "3": 12, "4": 55}


def test_catalog_list_and_show(capsys):
    assert cli.main(["catalog", "list", "--json"]) == 0
    names = {r["name"] for r in json.loads(capsys.readouterr().out)}
    assert {"quadruped", "hexapod", "snake6", "snake8", "loop8"} <= names
    assert cli.main(["catalog", "show", "quadruped", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["name"] == "quadruped"
    assert cli.main(["catalog", "show", "octopus"]) == 2
    assert "no catalog entry named 'octopus'" in capsys.readouterr().err


def test_walk_writes_a_recording_where_asked(tmp_path, capsys):
    rrd = tmp_path / "run.rrd"
    code = cli.main(["walk", "snake6", "--seconds", "0.5", "--record", str(rrd), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["recording"] == str(rrd) and rrd.stat().st_size > 0


def test_walk_no_record_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["walk", "snake6", "--seconds", "0.5", "--no-record", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["recording"] is None
    assert not (tmp_path / "runs").exists()
    assert cli.main(["walk", "snake6", "--no-record", "--viewer"]) == 2
    assert "cannot go with --no-record" in capsys.readouterr().err


def test_sweep_cli_writes_the_csv(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"robots": ["snake6"], "seconds": 0.5, "settle_s": 0.2,
                                "grid": {"period_scale": [1.0], "amplitude_scale": [0.5, 1.0]}}))
    out = tmp_path / "r.csv"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    lines = out.read_text().splitlines()
    assert lines[0].startswith("robot,") and len(lines) == 3
    assert cli.main(["sweep", str(tmp_path / "missing.json"), "--out", str(out)]) == 2


def test_walk_takes_an_assembly_option(tmp_path, capsys):
    shapes.snake(6, ids=[11, 12, 13, 14, 15, 16]).save(tmp_path / "s.json")
    code = cli.main(["walk", "--assembly", str(tmp_path / "s.json"), "--seconds", "0.5",
                     "--no-record", "--json"])
    assert code == 0
    assert json.loads(capsys.readouterr().out)["identified"] == "snake6"
    assert cli.main(["walk", "--no-record"]) == 2
    assert "needs a robot name or --assembly" in capsys.readouterr().err


def test_walk_bad_seconds_and_unwritable_output_exit_2(capsys):
    for bad in ("inf", "nan", "0", "0.001", "1e12", "abc"):
        assert cli.main(["walk", "snake6", "--seconds", bad, "--no-record"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and "--seconds" in err and len(err.splitlines()) == 1
    for command in (["discover", "quadruped"], ["walk", "quadruped", "--no-record"]):
        assert cli.main([*command, "--seed", "-1"]) == 2  # (discover crashed in numpy)
        assert "--seed: must be a non-negative integer" in capsys.readouterr().err
    assert cli.main(["reconfigure", "module-dies", "--colour", "red"]) == 2
    err = capsys.readouterr().err  # named after the subcommand, whose help lists its options
    assert "conro-mj reconfigure: unrecognized arguments: --colour red" in err
    assert "(see conro-mj reconfigure --help)" in err
    assert cli.main(["assemble", "quadruped", "--out", "/proc/no/such/robot.xml"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --out /proc/no/such/robot.xml: cannot write in /proc")
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_clashing_or_extra_arguments_exit_2_before_anything_runs(tmp_path, capsys):
    (tmp_path / "body.stl").mkdir()  # where assemble would write a mesh
    cases = [
        (["assemble", "quadruped", "--out", str(tmp_path / "r.xml")], "the mesh beside --out"),
        (["walk", "snake6", "--seconds", "1", "--record", str(tmp_path / "a.rrd"),
          "--no-record"], "exclude each other"),
        (["catalog", "list", "extra"], "catalog list takes no NAME"),
    ]
    for args, fragment in cases:
        assert cli.main(args) == 2
        assert fragment in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["body.stl"]  # nothing written


def test_walk_json_is_strict_json_when_the_robot_does_not_advance(capsys):
    assert cli.main(["walk", "snake6", "--seconds", "0.02", "--no-record", "--json"]) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=lambda c: 1 / 0)
    assert out["cost_of_transport"] is None or out["cost_of_transport"] >= 0


def test_walk_prints_the_runs_json_or_its_summary_lines(monkeypatch, capsys):
    from conro_mj.runs import pipeline

    run = pipeline.walk(shapes.snake(6), seconds=0.3, settle_s=0.2)
    monkeypatch.setattr(pipeline, "walk", lambda *a, **k: run)
    assert cli.main(["walk", "snake6", "--no-record", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == run.to_json()
    assert cli.main(["walk", "snake6", "--no-record"]) == 0
    assert capsys.readouterr().out.splitlines() == pipeline.summary_lines(run)


def test_walk_to_refuses_bad_goals_with_one_line(tmp_path):
    for args, says in [(["--to", "a", "1"], "argument --to: not a number: 'a'"),
                       (["--to", "1_0", "0"], "argument --to: not a number: '1_0'"),
                       (["--to", "1"], "argument --to: expected 2 arguments"),
                       (["--to", "nan", "1"], "must be a finite number"),
                       (["--to", "1.7e308", "1.7e308"], "more than 1000 m away"),
                       (["--to", "1", "1", "--heading", "10"], "exclude each other"),
                       (["--no-bench"], "--no-bench is how --heading is held"),
                       (["--to", "1", "0", "--no-bench"], "--no-bench is how --heading"),
                       (["--heading", "0", "--no-bench", "--to", "1", "0"], "exclude")]:
        r = subprocess.run([sys.executable, "-m", "conro_mj.cli", "walk", "quadruped",
                            "--no-record", *args], capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], lines


def test_walk_to_an_unknown_shape_with_catalog_only_exits_3(tmp_path, capsys):
    shapes.snake(5).save(tmp_path / "s5.json")
    code = cli.main(["walk", "--assembly", str(tmp_path / "s5.json"), "--catalog-only",
                     "--to", "1", "0", "--no-record", "--json"])
    assert code == 3
    assert json.loads(capsys.readouterr().out)["identified"] is None


def test_walk_to_the_start_or_a_huge_heading_is_refused():
    for args, says in [(["--to", "0", "0"], "nothing to walk to"),
                       (["--heading", "1e300"], "a heading is degrees in [-360, 360]")]:
        r = subprocess.run([sys.executable, "-m", "conro_mj.cli", "walk", "quadruped",
                            "--no-record", *args], capture_output=True, text=True, cwd=ROOT)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and says in lines[0], r.stderr
