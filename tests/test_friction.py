"""The floor friction is a scene parameter: its value governs floor contacts, changes the
walk, and bad values are refused as input errors."""

import json

import mujoco
import pytest

from conro_mj import cli
from conro_mj.errors import InputError
from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.model import build_model
from conro_mj.runs import pipeline, sweep


def _floor_contacts(robot, sim):
    floor = mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    d = sim.data
    return [d.contact[i] for i in range(d.ncon)
            if floor in (d.contact[i].geom1, d.contact[i].geom2)]


@pytest.mark.parametrize("friction", [None, 0.1, 1.0])
def test_floor_friction_governs_every_floor_contact(friction):
    robot = build_model(shapes.snake(3), friction=friction)
    sim = Sim(robot)
    sim.settle(0.2)
    contacts = _floor_contacts(robot, sim)
    assert contacts
    expect = mod.FLOOR_FRICTION if friction is None else friction
    assert mod.FLOOR_FRICTION == 0.3
    for c in contacts:  # the floor's value, not the max with the module's 0.8
        assert c.friction[0] == pytest.approx(expect)
        assert c.friction[0] != mod.MODULE_FRICTION[0]


def test_friction_changes_the_walk():
    q = shapes.quadruped()
    low = pipeline.walk(q, seconds=2.0, friction=0.3).walk
    high = pipeline.walk(q, seconds=2.0, friction=1.0).walk
    # the same inputs give the same run, so a floor that did not reach the physics would
    # give equal distances; the re-tuned gait is meant to be robust to it (12 mm in 2 s)
    assert abs(low.distance_m - high.distance_m) > 0.005


@pytest.mark.parametrize("bad", ["0", "-1", "nan", "inf"])
def test_bad_friction_is_refused_with_exit_2(bad, capsys):
    for cmd in (["walk", "snake6", "--no-record"], ["discover", "snake6"]):
        assert cli.main([*cmd, "--friction", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: --friction must be a positive")
    with pytest.raises(InputError, match="friction must be a positive finite"):
        build_model(shapes.snake(2), friction=float(bad))


def test_a_friction_beyond_the_physical_range_is_refused(capsys):
    from conro_mj.robot import module as mod

    over = mod.FLOOR_FRICTION_MAX * 1.5
    assert cli.main(["walk", "snake6", "--no-record", "--friction", f"{over:g}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "must be at most" in err[0], err
    with pytest.raises(InputError, match="friction must be at most"):
        build_model(shapes.snake(2), friction=over)
    assert build_model(shapes.snake(2), friction=mod.FLOOR_FRICTION_MAX).friction == 2.0


def test_walk_json_reports_the_friction(capsys):
    assert cli.main(["walk", "snake6", "--seconds", "0.1", "--friction", "0.5",
                     "--no-record", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["friction"] == 0.5


def test_sweep_spec_friction_key_and_column(tmp_path):
    spec = sweep.check_spec({"robots": ["snake6"], "friction": [0.3, 1.0]})
    assert spec["friction"] == [0.3, 1.0]
    assert sweep.check_spec({"robots": ["snake6"]})["friction"] == [mod.FLOOR_FRICTION]
    for bad in (0, -0.1, "x", [], [0.3, float("inf")], True):
        with pytest.raises(ValueError, match="sweep 'friction'"):
            sweep.check_spec({"robots": ["snake6"], "friction": bad})
    rows = sweep.sweep(["snake6"], {}, 0.1, workers=1, settle_s=0.1, friction=[0.3, 1.0],
                       progress=False)
    assert [r["friction"] for r in rows] == [0.3, 1.0]
    path = sweep.write_csv(rows, tmp_path / "r.csv")
    assert path.read_text().splitlines()[0].split(",")[1] == "friction"
