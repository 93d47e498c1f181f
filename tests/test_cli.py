"""The conro-mj command line and the main script: outputs and the error path."""

import json
import subprocess
import sys
from pathlib import Path

import mujoco

from conro_mj import cli, shapes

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
    assert r.stderr.strip().splitlines() == ["error: modules[0].id 0 is reserved for the host"]
    assert "Traceback" not in r.stderr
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
