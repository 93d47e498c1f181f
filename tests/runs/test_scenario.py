"""Scenario files: parsing, event order, and refusals before anything runs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from conro_mj.runs import scenario
from conro_mj.runs.scenario import ScenarioError, from_dict

ROOT = Path(__file__).resolve().parents[2]


def _quad(events, **extra):
    return {"robot": "quadruped", "seconds": 20, "events": events} | extra


def test_events_come_in_time_order_and_keep_their_fields():
    sc = from_dict(_quad([{"at": 8.0, "undock": {"module": 9}},
                          {"at": 2.0, "kill": {"module": 3}},
                          {"at": 9.0, "dock": {"active": 9, "passive": 7, "port": 4}}]))
    assert [(e.at, e.kind, e.module) for e in sc.events] == [
        (2.0, "kill", 3), (8.0, "undock", 9), (9.0, "dock", 9)]
    assert (sc.events[2].passive, sc.events[2].port) == (7, 4)
    assert sc.events[2].to_json() == {"at": 9.0,
                                      "dock": {"active": 9, "passive": 7, "port": 4}}


def _with_spare(events):
    from conro_mj.robot import shapes

    robot = shapes.snake(8).to_json() | {"host": {"module": 1, "port": 4},
                                         "spare": [{"id": 9, "position": [0.7, 0.0, 0.02]}]}
    return {"robot": robot, "seconds": 20, "events": events}


def test_a_merge_names_the_module_and_closes_its_latch_for_later_events():
    sc = from_dict(_with_spare([{"at": 1.0, "merge": {"module": 8}}]))
    assert [(e.kind, e.module) for e in sc.events] == [("merge", 8)]
    assert sc.events[0].to_json() == {"at": 1.0, "merge": {"module": 8}}
    with pytest.raises(ScenarioError, match="module 8's latch is already closed"):
        from_dict(_with_spare([{"at": 1.0, "merge": {"module": 8}},
                               {"at": 2.0, "merge": {"module": 8}}]))
    later = from_dict(_with_spare([{"at": 1.0, "merge": {"module": 8}},
                                   {"at": 5.0, "undock": {"module": 8}}]))
    assert [e.kind for e in later.events] == ["merge", "undock"]


def test_a_merge_may_meet_the_part_an_earlier_undock_left():
    from conro_mj.robot import shapes

    data = {"robot": shapes.snake(8).to_json(), "seconds": 20,
            "events": [{"at": 0.5, "undock": {"module": 4}}, {"at": 1, "merge": {"module": 8}}]}
    assert [e.kind for e in from_dict(data).events] == ["undock", "merge"]
    data["events"] = data["events"][1:]
    with pytest.raises(ScenarioError, match="no other robot to merge with then"):
        from_dict(data)


@pytest.mark.parametrize("events, fragment", [
    ([{"at": 1, "merge": {"module": 8}}], "no other robot to merge with"),
    ([{"at": 1, "merge": {"module": 3}}], "module 3's latch is already closed"),
    ([{"at": 1, "merge": {"module": 99}}], "module 99 is not in the scene"),
    ([{"at": 1, "merge": {"active": 8}}], "events[0].merge is missing key 'module'"),
])
def test_bad_merges_are_refused(events, fragment):
    from conro_mj.robot import shapes

    data = {"robot": shapes.snake(8).to_json(), "seconds": 20, "events": events}
    if "alone" not in fragment and "other robot" not in fragment:
        data = _with_spare(events)
    with pytest.raises(ScenarioError) as e:
        from_dict(data)
    assert fragment in str(e.value)


def test_an_inline_assembly_is_a_robot():
    from conro_mj.robot import shapes

    sc = from_dict({"robot": shapes.snake(3).to_json(), "seconds": 5})
    assert sorted(sc.assembly.ids) == [1, 2, 3] and sc.events == ()


@pytest.mark.parametrize("events, fragment", [
    ([{"at": 1, "undock": {"module": 42}}], "module 42 is not in the scene"),
    ([{"at": 1, "undock": {"module": 7}}, {"at": 2, "undock": {"module": 7}}],
     "module 7's latch is already open"),
    ([{"at": 1, "dock": {"active": 3, "passive": 2, "port": 3}}],
     "module 3's latch is already closed"),
    ([{"at": 1, "undock": {"module": 3}}, {"at": 2, "dock": {"active": 3, "passive": 7,
                                                             "port": 4}}],
     "port 4 of module 7 is already used"),
    ([{"at": 1, "undock": {"module": 3}}, {"at": 2, "dock": {"active": 3, "passive": 2,
                                                             "port": 3}}],
     "port 3 of module 2 holds the host cable"),
    ([{"at": 1, "kill": {"module": 3}}, {"at": 2, "undock": {"module": 3}}],
     "module 3 has no power since an earlier kill"),
    ([{"at": 1, "undock": {"module": 3}}, {"at": 2, "dock": {"active": 3, "passive": 3,
                                                             "port": 2}}],
     "cannot dock into itself"),
    ([{"at": 1, "undock": {"module": 3}}, {"at": 2, "dock": {"active": 3, "passive": 9,
                                                             "port": 1}}],
     "port 1 is not a passive port"),
    ([{"at": 25, "kill": {"module": 3}}], "not within the run's 20 s"),
    ([{"at": -1, "kill": {"module": 3}}], "events[0].at must be a finite number >= 0"),
    ([{"at": 1, "kill": {"module": 3}, "undock": {"module": 3}}], "exactly one of"),
    ([{"at": 1, "explode": {"module": 3}}], "unknown key 'explode'"),
    ([{"kill": {"module": 3}}], "events[0] is missing key 'at'"),
    ([{"at": 10 ** 400, "kill": {"module": 3}}], "events[0].at must be a finite number"),
    ([{"at": 1, "kill": {"id": 3}}], "events[0].kill is missing key 'module'"),
    ([{"at": 1, "dock": {"active": 3, "port": 2}}], "events[0].dock is missing key 'passive'"),
    ([{"at": 1, "dock": {"active": 3, "passive": 9, "port": 2, "latch": 1}}],
     "events[0].dock has unknown key 'latch'"),
    ([{"at": 1, "kill": {"module": "3"}}], "events[0].kill.module must be an integer"),
    ("soon", "events must be a list"),
])
def test_bad_events_are_refused_naming_the_entry(events, fragment):
    with pytest.raises(ScenarioError) as e:
        from_dict(_quad(events))
    assert fragment in str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("data, fragment", [
    ({"seconds": 5}, "scenario is missing key 'robot'"),
    ({"robot": "quadruped"}, "scenario is missing key 'seconds'"),
    ({"robot": "quadruped", "seconds": 0}, "seconds must be a positive finite number"),
    ({"robot": "quadruped", "seconds": 5, "loss": 1.0}, "loss must be below 1"),
    ({"robot": "quadruped", "seconds": 5, "seed": -5}, "seed must be a non-negative integer"),
    ({"robot": "quadruped", "seconds": 1e300}, "seconds must be at most 3600"),
    ({"robot": "quadruped", "seconds": 5, "description": {"a": 1}},
     "description must be a string"),
    ({"robot": "quadruped", "seconds": 5, "colour": 1}, "unknown key 'colour'"),
    ({"robot": 5, "seconds": 5}, "robot must be a name or an assembly"),
    ({"robot": "tricycle", "seconds": 5}, "robot 'tricycle' is neither"),
    ([], "scenario must be an object"),
])
def test_bad_scenarios_are_refused(data, fragment):
    with pytest.raises(Exception) as e:
        from_dict(data)
    assert fragment in str(e.value)


def test_shipped_scenarios_load():
    names = scenario.named()
    assert {"quadruped-drops-leg", "module-dies", "snake-closes-loop"} <= set(names)
    for name in names:
        sc = scenario.load_scenario(name)
        assert sc.events and sc.seconds > max(e.at for e in sc.events)


@pytest.mark.parametrize("content, fragment", [
    ('{"robot": "quadruped", "seconds": 10, "events": [{"at": 1, "undock": {"module": 99}}]}',
     "module 99 is not in the scene"),
    ("", "is empty"),
    ("{", "not valid JSON"),
])
def test_the_command_refuses_a_bad_scenario_with_exit_2(tmp_path, content, fragment):
    f = tmp_path / "bad.json"
    f.write_text(content)
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "reconfigure.py"), str(f),
                        "--no-record"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert fragment in r.stderr and r.stderr.startswith("error: ")
    assert not r.stdout


def test_an_unknown_scenario_name_is_refused():
    with pytest.raises(ScenarioError, match="neither a scenario file nor a shipped scenario"):
        scenario.load_scenario("quadruped-explodes")


def test_shipped_files_are_plain_json():
    for f in scenario.SCENARIO_DIR.glob("*.json"):
        assert isinstance(json.loads(f.read_text()), dict)
