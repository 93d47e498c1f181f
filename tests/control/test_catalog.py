"""Catalog files: every entry loads, is identified, and bad files are refused clearly."""

import json
import shutil

import pytest

from conro_mj.control import catalog as cat
from conro_mj.robot import shapes
from conro_mj.topology.identification import canonical_key

REQUIRED = {"snake6", "snake8", "quadruped", "hexapod", "loop8"}


def test_catalog_has_the_required_robots_with_roles_for_every_module():
    catalog = cat.load_catalog()
    names = {e.name for e in catalog}
    assert REQUIRED <= names
    for entry in catalog:
        spec = entry.data
        assert set(spec.roles) == set(spec.assembly.ids)
        assert spec.gait.roles, f"{entry.name} has a gait with no moving role"


def test_catalog_keys_match_the_builders():
    catalog = cat.load_catalog()
    for name, build in (("quadruped", shapes.quadruped), ("hexapod", shapes.hexapod),
                        ("snake6", lambda: shapes.snake(6)), ("loop8", lambda: shapes.loop(8))):
        key = canonical_key(build().configuration())
        assert catalog.lookup(key).name == name


def copy_catalog(tmp_path, edit=None, name="quadruped.json"):
    d = tmp_path / "cat"
    shutil.copytree(cat.CATALOG_DIR, d)
    if edit:
        data = json.loads((d / name).read_text())
        edit(data)
        (d / name).write_text(json.dumps(data))
    return d


@pytest.mark.parametrize("edit, fragment", [
    (lambda d: d.pop("gait"), "quadruped.json: missing key 'gait'"),
    (lambda d: d["roles"].pop("9"), "quadruped.json: roles: module 9 has no role"),
    (lambda d: d["roles"].update({"44": "x"}), "roles: '44' is not a module of the assembly"),
    (lambda d: d["gait"]["roles"].update({"tail": {}}), "'tail' is not a role of this entry"),
    (lambda d: d["gait"].update({"period_s": 0}), "gait.period_s must be a positive finite number"),
    (lambda d: d["gait"]["roles"]["leg_front_left"].update(
        {"pitch": {"amplitude_deg": 80, "offset_deg": 30}}), "exceeds the joint range"),
    (lambda d: d["gait"]["heading"].update({"role": "nobody"}), "heading.role must name"),
    (lambda d: d["assembly"]["docks"][0].update({"port": 7}), "assembly: docks[0].port 7"),
    (lambda d: d.update({"name": "hexapod"}), "the name 'hexapod' is used by another entry"),
    (lambda d: d["gait"].update({"roles": []}), "gait.roles must map role names"),
    (lambda d: d["gait"].update({"rolls": "false"}), "gait.rolls must be true or false"),
    (lambda d: d["gait"]["heading"].update({"deg": "x"}), "gait.heading.deg must be a finite"),
    (lambda d: d["gait"].update({"period_s": float("inf")}), "period_s must be a positive"),
])
def test_bad_catalog_files_are_refused_with_the_file_named(tmp_path, edit, fragment):
    d = copy_catalog(tmp_path, edit)
    with pytest.raises(cat.CatalogError) as e:
        cat.load_catalog(d)
    assert fragment in str(e.value)


def test_two_files_with_the_same_robot_are_refused(tmp_path):
    d = copy_catalog(tmp_path)
    data = json.loads((d / "snake6.json").read_text())
    data["name"] = "snake6_again"
    (d / "zz.json").write_text(json.dumps(data))
    with pytest.raises(cat.CatalogError, match="are the same configuration"):
        cat.load_catalog(d)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(cat.CatalogError, match="known: hexapod, loop6, loop8"):
        cat.find(cat.load_catalog(), "octopus")
