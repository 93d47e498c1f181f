"""Assembly JSON parsing and validation: every refusal names the offending entry."""

import json

import pytest

from conro_mj.robot import shapes
from conro_mj.robot.assembly import AssemblyError, from_dict, load_assembly

BASE = {
    "modules": [{"id": 2}, {"id": 7}, {"id": 1}],
    "docks": [
        {"active": 2, "passive": 7, "port": 3, "orientation": "belly-down"},
        {"active": 1, "passive": 2, "port": 2},
    ],
    "host": {"module": 2, "port": 3},
    "joints": {"7": {"yaw": 0, "pitch": 30}},
    "spare": [{"id": 12, "position": [0.3, 0, 0.02], "euler_deg": [0, 0, 90]}],
}


def variant(**changes):
    d = json.loads(json.dumps(BASE))
    for key, value in changes.items():
        if value is None:
            d.pop(key)
        else:
            d[key] = value
    return d


def test_issue_example_parses_and_round_trips(tmp_path):
    a = from_dict(BASE)
    assert a.ids == [2, 7, 1]
    assert a.docks[1].orientation == "belly-down"  # default
    assert a.host.module == 2 and a.host.port == 3
    assert a.joints == {7: {"yaw": 0.0, "pitch": 30.0}}
    assert a.spare[0].id == 12 and a.spare[0].euler_deg == (0, 0, 90)
    path = tmp_path / "a.json"
    a.save(path)
    assert load_assembly(path) == a


@pytest.mark.parametrize(
    "data, fragment",
    [
        (variant(modules=None), "missing key 'modules'"),
        (variant(modules="x"), "modules must be a list"),
        (variant(modules=[{"id": 2}, {"idd": 7}, {"id": 1}]), "modules[1] is missing key 'id'"),
        (variant(modules=[{"id": 2}, {"id": "7"}, {"id": 1}]), "modules[1].id must be an integer"),
        (variant(modules=[{"id": 2}, {"id": 7}, {"id": 1, "type": "x"}]), "modules[2].type"),
        (variant(modules=[{"id": 2}, {"id": 0}, {"id": 1}]), "modules[1].id 0 is reserved"),
        (variant(modules=[{"id": 2}, {"id": -7}, {"id": 1}]), "modules[1].id -7 is negative"),
        (variant(modules=[{"id": 2}, {"id": 7}, {"id": 2}]), "modules[2].id 2 is a duplicate"),
        (variant(modules=[{"id": 2}, {"id": 70000}, {"id": 1}]), "modules[1].id 70000 is above"),
        (variant(spare=[{"id": 7, "position": [1, 0, 0]}]), "spare[0].id 7 is a duplicate"),
        (variant(spare=[{"id": 9}]), "spare[0] is missing key 'position'"),
        (variant(spare=[{"id": 9, "position": [1, 0]}]), "spare[0].position must be a list of 3"),
        (variant(docks=[{"active": 2, "passive": 7, "port": 3}, {"active": 1, "passive": 2}]),
         "docks[1] is missing key 'port'"),
        (variant(docks=[{"active": 2, "passive": 7, "port": 3},
                        {"active": 1, "passive": 2, "port": 5}]), "docks[1].port 5 is outside 1-4"),
        (variant(docks=[{"active": 2, "passive": 7, "port": 3},
                        {"active": 1, "passive": 2, "port": 1}]),
         "docks[1]: a dock is port 1 (active) into port 2, 3 or 4"),
        (variant(docks=[{"active": 2, "passive": 7, "port": 3},
                        {"active": 1, "passive": 2, "port": 2, "active_port": 3}]),
         "docks[1]: a dock is port 1 (active) into port 2, 3 or 4; active_port 3"),
        (variant(docks=[{"active": 2, "passive": 7, "port": 3},
                        {"active": 1, "passive": 2, "port": 2, "orientation": "sideways"}]),
         "docks[1].orientation must be"),
        (variant(docks=[{"active": 2, "passive": 7, "port": 3},
                        {"active": 1, "passive": 8, "port": 2}]),
         "docks[1].passive: module 8 is not in modules"),
        (variant(docks=[{"active": 2, "passive": 7, "port": 3},
                        {"active": 1, "passive": 7, "port": 3}]),
         "docks[1]: port 3 of module 7 is already used by docks[0]"),
        (variant(docks=[{"active": 2, "passive": 7, "port": 3},
                        {"active": 2, "passive": 1, "port": 3}]),
         "docks[1]: port 1 of module 2 is already used by docks[0]"),
        (variant(host={"module": 7, "port": 3}), "host: port 3 of module 7 is already used"),
        (variant(host={"module": 7, "port": 0}), "host.port 0 is outside 1-4"),
        (variant(host={"module": 4, "port": 2}), "host.module: module 4 is not in modules"),
        (variant(joints={"7": {"yaw": 0, "pitch": 120}}),
         "joints[7].pitch = 120.0 deg is outside the joint range"),
        (variant(joints={"7": {"roll": 3}}), "joints[7] has unknown key 'roll'"),
        (variant(joints={"5": {"yaw": 3}}), "joints[5]: module 5 is not in modules"),
        (variant(joints={"7": {"yaw": "a"}}), "joints[7].yaw must be a finite number"),
        (variant(extra=1), "assembly has unknown key 'extra'"),
    ],
)
def test_validation_names_the_entry(data, fragment):
    with pytest.raises(AssemblyError) as e:
        from_dict(data)
    assert fragment in str(e.value)
    assert "\n" not in str(e.value)


def test_overlap_names_both_modules():
    # A chain bent by 90 degrees at three yaw joints runs back into itself.
    data = {
        "modules": [{"id": i} for i in (1, 2, 3, 4, 5)],
        "docks": [{"active": i, "passive": i + 1, "port": 3} for i in (1, 2, 3, 4)],
        "joints": {str(i): {"yaw": 90} for i in (2, 3, 4)},
    }
    with pytest.raises(AssemblyError) as e:
        from_dict(data)
    msg = str(e.value)
    assert "overlap" in msg
    assert msg.count("modules ") == 1 and " and " in msg


def test_loop_that_does_not_close_is_refused():
    a = shapes.loop(6).to_json()
    a["joints"] = {k: {"yaw": 0, "pitch": -50} for k in a["joints"]}
    with pytest.raises(AssemblyError) as e:
        from_dict(a)
    assert "does not close" in str(e.value)


def test_bad_json_file_and_missing_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{nope")
    with pytest.raises(AssemblyError, match="not valid JSON"):
        load_assembly(bad)
    with pytest.raises(AssemblyError, match="cannot read"):
        load_assembly(tmp_path / "missing.json")


# What the old Assembly.to_dict gave for BASE turned by 45 degrees (captured before the rename):
# every key filled in, numbers as floats, the default orientation written out.
BASE_JSON = {
    "modules": [{"id": 2}, {"id": 7}, {"id": 1}],
    "docks": [{"active": 2, "passive": 7, "port": 3, "orientation": "belly-down"},
              {"active": 1, "passive": 2, "port": 2, "orientation": "belly-down"}],
    "host": {"module": 2, "port": 3},
    "joints": {"7": {"yaw": 0.0, "pitch": 30.0}},
    "spare": [{"id": 12, "position": [0.3, 0.0, 0.02], "euler_deg": [0.0, 0.0, 90.0]}],
    "euler_deg": [0.0, 0.0, 45.0],
}


def test_to_json_is_the_old_to_dict_and_reads_back():
    a = from_dict(variant(euler_deg=[0, 0, 45]))
    assert a.to_json() == BASE_JSON
    assert a.to_dict() == a.to_json()  # the old name still answers
    assert from_dict(a.to_json()) == a


@pytest.mark.parametrize("name", sorted(shapes.BUILDERS))
def test_every_builder_shape_round_trips_through_to_json(name, tmp_path):
    a = shapes.BUILDERS[name]()
    assert from_dict(a.to_json()) == a
    a.save(tmp_path / "a.json")
    assert json.loads((tmp_path / "a.json").read_text()) == a.to_json()


def test_a_catalog_entry_given_as_an_assembly_says_what_it_is():
    from conro_mj.control.catalog import CATALOG_DIR

    entry = json.loads((CATALOG_DIR / "snake6.json").read_text())
    with pytest.raises(AssemblyError, match="a catalog entry, not an assembly: name it "
                                            "\\('snake6'\\)"):
        from_dict(entry)
    assert len(from_dict(entry["assembly"]).modules) == 6
