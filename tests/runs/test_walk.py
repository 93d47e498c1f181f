"""The whole pipeline walks every catalog robot; the mapping, not the IDs, drives the gait."""

import dataclasses
import json
import math
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conro_mj.control import catalog as cat
from conro_mj.control.gait import Gait, JointWave, run_gait
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Assembly, Dock, Host, ModuleSpec, from_dict
from conro_mj.runs import pipeline
from conro_mj.topology.identification import Catalog, identify
from tests.readme import README

ROOT = Path(__file__).resolve().parents[2]
SECONDS = 5.0  # the relabelling check: equality needs no long run
FULL = 20.0  # the documented table's run length (scripts/bench_gaits.py)
GUARD = 0.05  # each distance within this share of docs/catalog.md's, either way
CATALOG = cat.load_catalog()


def test_readme_table_lists_every_catalog_robot():
    assert set(README) == {e.name for e in CATALOG}


@pytest.mark.parametrize("name", sorted(e.name for e in CATALOG))
def test_catalog_gait_keeps_its_readme_distance(name):
    """The whole pipeline over the README's 20 s: within 5% of the README distance, measured
    on the versions the README names (the same inputs give the same run: a change of 5%
    shows, either way), no tipping, and physical."""
    spec = cat.find(CATALOG, name)
    run = pipeline.walk(spec.assembly, seconds=FULL, catalog=CATALOG)
    assert run.identification.match == name
    w = run.walk
    assert w.distance_m == pytest.approx(float(README[name]["distance_m"]), rel=GUARD)
    # at the 0.3 floor the open-loop snakes drift (README: up to 36 deg); not more than 45
    assert w.heading_error_deg <= 45.0
    assert not w.tipped
    assert w.validity.physical, w.validity


@pytest.mark.parametrize("name", sorted(e.name for e in CATALOG))
def test_catalog_gait_does_not_tip_from_perturbed_starts(name):
    """Three seeded starts, each joint moved by up to 0.5 degrees: a gait that only works
    from the exact default pose fails; 10 s each, at least half the README's 20 s pace."""
    spec = cat.find(CATALOG, name)
    for seed in (11, 12, 13):
        w = pipeline.walk(spec.assembly, seconds=10.0, catalog=CATALOG, seed=seed).walk
        assert not w.tipped, f"{name} tipped from start seed {seed}"
        assert w.distance_m >= 0.5 * 0.5 * float(README[name]["distance_m"]), seed


def relabel(assembly, seed, host):
    """Same robot, other IDs, shuffled entries, host cable on another free port."""
    rng = random.Random(seed)
    new = dict(zip(assembly.ids, rng.sample(range(100, 999), len(assembly.ids)), strict=True))
    d = assembly.to_json()
    d["modules"] = [{"id": new[m["id"]]} for m in d["modules"]]
    d["docks"] = [dict(k, active=new[k["active"]], passive=new[k["passive"]]) for k in d["docks"]]
    d["host"] = {"module": new[host[0]], "port": host[1]}
    d["joints"] = {str(new[int(m)]): a for m, a in d.get("joints", {}).items()}
    rng.shuffle(d["modules"])
    rng.shuffle(d["docks"])
    return from_dict(d), new


@pytest.mark.parametrize("name, host", [("quadruped", (5, 3)), ("hexapod", (6, 2))])
def test_relabelled_robot_with_other_host_port_walks_the_same(name, host):
    spec = cat.find(CATALOG, name)
    ref = pipeline.walk(spec.assembly, seconds=SECONDS, catalog=CATALOG)
    other, new = relabel(spec.assembly, seed=7, host=host)
    run = pipeline.walk(other, seconds=SECONDS, catalog=CATALOG)
    assert run.identification.match == name
    assert {new[m]: r for m, r in ref.identification.mapping.items()} == \
        run.identification.mapping
    assert run.discovery.order[1] == new[host[0]]  # discovery did start elsewhere
    assert run.walk.distance_m == ref.walk.distance_m  # bit for bit: nothing uses IDs
    assert run.walk.max_tilt_deg == ref.walk.max_tilt_deg
    assert run.walk.mean_power_w == ref.walk.mean_power_w


def test_mapping_decides_who_does_what():
    """Swapping two legs' roles in the mapping changes the motion: roles drive the modules."""
    spec = cat.find(CATALOG, "quadruped")
    sensed = pipeline.sense(spec.assembly)
    found = pipeline.discover_links(sensed)
    who = identify(found, CATALOG)
    swapped = dict(who.mapping)
    inv = {r: m for m, r in swapped.items()}
    a, b = inv["leg_front_left"], inv["spine_rear"]
    swapped[a], swapped[b] = swapped[b], swapped[a]
    good = run_gait(pipeline.sense(spec.assembly).sim, spec.gait, who.mapping, 2.0)
    bad = run_gait(sensed.sim, spec.gait, swapped, 2.0)
    assert abs(good.distance_m - bad.distance_m) > 0.05


def test_main_command_json(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "assemble_and_walk.py"),
                        "quadruped", "--seconds", "2", "--json"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("identified", "mapping", "distance_m", "speed_mps", "seconds", "tipped",
                "cost_of_transport"):
        assert key in out
    assert out["identified"] == "quadruped"
    assert out["mapping"]["7"] == "spine_front"
    assert out["seconds"] == pytest.approx(2.0)
    api = pipeline.walk(shapes.quadruped(), seconds=2.0, catalog=CATALOG).walk
    assert out["distance_m"] == pytest.approx(api.distance_m, abs=1e-4) and api.distance_m > 0


def three_legged_quadruped(tmp_path):
    q = shapes.quadruped()  # without its last leg (module 5, the last dock)
    odd = dataclasses.replace(q, modules=q.modules[:-1], docks=q.docks[:-1])
    path = tmp_path / "three_legs.json"
    odd.save(path)
    return path


def test_unknown_configuration_walks_a_synthesized_gait(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "assemble_and_walk.py"),
                        str(three_legged_quadruped(tmp_path)), "--seconds", "2", "--json",
                        "--no-record"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["identified"] is None and out["gait_source"] == "synthesized"
    assert out["nearest"][0][0] == "quadruped"
    assert sorted(out["mapping"]) == ["1", "2", "3", "7", "9"]
    assert out["displacement_m"] >= abs(out["distance_m"])
    assert out["robot_length_m"] > 0 and isinstance(out["tipped"], bool)


def test_unknown_configuration_text_says_it_synthesized(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "assemble_and_walk.py"),
                        str(three_legged_quadruped(tmp_path)), "--seconds", "1",
                        "--no-record"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "unknown configuration (nearest: quadruped" in r.stdout
    assert "synthesized a gait from its structure" in r.stdout


def test_catalog_only_exits_3_with_nearest_and_does_not_walk(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "assemble_and_walk.py"),
                        str(three_legged_quadruped(tmp_path)), "--json", "--catalog-only",
                        "--no-record"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    out = json.loads(r.stdout)
    assert out["identified"] is None and out["gait_source"] is None
    assert out["nearest"][0][0] == "quadruped"
    assert "distance_m" not in out


def test_seed_perturbs_the_start_and_repeats():
    spec = cat.find(CATALOG, "snake6")
    runs = [pipeline.walk(spec.assembly, seconds=1.0, catalog=CATALOG, seed=s).walk.distance_m
            for s in (None, 1, 1, 2)]
    assert runs[1] == runs[2]
    assert len({runs[0], runs[1], runs[3]}) == 3


def test_bad_name_exits_2(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "assemble_and_walk.py"),
                        "octopus"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.startswith("error: ")


# --- symmetric robots: one physical anchor, identical walks -----------------------------------

SYMMETRIC_SECONDS = 3.0  # of gait: enough to roll, short enough for the suite


def pinwheel(host=(1, 3)):
    """Four modules lying flat, each docked into the next one's side port 2 (a square that
    closes with straight joints): |Aut| = 4, a quarter turn. Built by hand, validated."""
    modules = tuple(ModuleSpec(i) for i in range(1, 5))
    docks = tuple(Dock(i, i % 4 + 1, 2) for i in range(1, 5))
    d = Assembly(modules, docks, Host(*host)).to_json()
    return from_dict(d)


def pinwheel_gait():
    """Each corner's pitch and yaw a quarter period after the previous corner's."""
    roles = {f"link_{j}": {"pitch": JointWave(math.radians(30), 0.0, (j - 1) / 4),
                           "yaw": JointWave(math.radians(20), 0.0, (j - 1) / 4 + 0.25)}
             for j in range(1, 5)}
    return Gait(1.0, roles, "link_1", 0.0)


def travelling_wave(n, offset_deg, amplitude_deg=20.0, period=0.8):
    """A uniform pitch wave round a ring of n (link_1 .. link_n), heading 180 deg. It hardly
    rolls loop6 (8 mm in 3 s); the test it serves is about equality, not speed."""
    roles = {f"link_{j}": {"pitch": JointWave(math.radians(amplitude_deg),
                                              math.radians(offset_deg), -(j - 1) / n)}
             for j in range(1, n + 1)}
    return dataclasses.replace(cat.find(CATALOG, "loop8").gait, period=period, roles=roles)


def entry_catalog(name, assembly, gait):
    """A one-entry catalog for a robot the shipped catalog does not know."""
    roles = {m: f"link_{m}" for m in assembly.ids}
    spec = cat.RobotSpec(name, "", assembly, roles, gait, ROOT / "catalog")
    return Catalog([cat.reference_entry(spec)])


def ring_turn(n, k):
    """Ring module j -> j + k (ids 1..n): the automorphism that moves the host k modules on."""
    return {j: (j - 1 + k) % n + 1 for j in range(1, n + 1)}


SYMMETRIC = {
    # name: (reference assembly, catalog, [(seed, equivalent host, automorphism old -> old)])
    "loop8": lambda: (cat.find(CATALOG, "loop8").assembly, CATALOG,
                      [(1, (1, 2), ring_turn(8, 0)), (2, (4, 2), ring_turn(8, 3)),
                       (3, (8, 2), ring_turn(8, 7))]),
    "loop6": lambda: (shapes.loop(6), entry_catalog("loop6", shapes.loop(6),
                                                     travelling_wave(6, -60.0)),
                      [(4, (1, 2), ring_turn(6, 0)), (5, (3, 2), ring_turn(6, 2))]),
    "pinwheel": lambda: (pinwheel(), entry_catalog("pinwheel", pinwheel(), pinwheel_gait()),
                         [(6, (3, 3), ring_turn(4, 2)), (7, (4, 3), ring_turn(4, 3))]),
}


@pytest.mark.parametrize("name", sorted(SYMMETRIC))
def test_symmetric_robot_relabelled_shuffled_rehosted_walks_bit_for_bit_the_same(name):
    """Other IDs, shuffled module and dock lists, the host on an equivalent port: every
    physical module gets the role its place has in the reference run, and the walk is equal
    to the last bit."""
    reference, catalog, variants = SYMMETRIC[name]()
    ref = pipeline.walk(reference, seconds=SYMMETRIC_SECONDS, catalog=catalog)
    assert ref.identification.automorphisms > 1 and ref.identification.anchored
    for seed, host, turn in variants:
        other, new = relabel(reference, seed, host)
        run = pipeline.walk(other, seconds=SYMMETRIC_SECONDS, catalog=catalog)
        assert run.identification.match == ref.identification.match
        assert run.identification.mapping == {
            new[turn[m]]: role for m, role in ref.identification.mapping.items()}
        assert run.walk.distance_m == ref.walk.distance_m
        assert run.walk.mean_power_w == ref.walk.mean_power_w
        np.testing.assert_array_equal(run.walk.com_path, ref.walk.com_path)  # all the way


def test_loop8_host_on_a_port_off_the_reference_orbit_still_walks_the_same():
    """Port 4 is not equivalent to the catalog's port 2: the fallback (the cable's module at
    the smallest canonical position it can take) gives that module link_1 all the same."""
    spec = cat.find(CATALOG, "loop8")
    ref = pipeline.walk(spec.assembly, seconds=SYMMETRIC_SECONDS, catalog=CATALOG)
    other, new = relabel(spec.assembly, 8, (3, 4))
    run = pipeline.walk(other, seconds=SYMMETRIC_SECONDS, catalog=CATALOG)
    assert run.identification.anchored is False
    turn = ring_turn(8, 2)
    assert run.identification.mapping == {
        new[turn[m]]: role for m, role in ref.identification.mapping.items()}
    assert run.walk.distance_m == ref.walk.distance_m


ROTATION_SECONDS = 4.0  # the 20 s runs are in scripts/bench_loop_rotations.py


@pytest.mark.parametrize("k", range(8))
def test_loop8_rolls_a_diameter_from_each_of_its_8_rotations(k):
    """The ring turned by k modules in its plane (module 1 + k resting where module 1 rests
    in the catalog pose; the host stays on module 1): the tilt readings pick the matching
    automorphism and the ring rolls at least its diameter."""
    spec = cat.find(CATALOG, "loop8")
    turned = dataclasses.replace(spec.assembly, euler_deg=(0.0, 45.0 * k, 0.0))
    run = pipeline.walk(turned, seconds=ROTATION_SECONDS, catalog=CATALOG)
    assert run.sensed.robot.root == 1 + k  # the module resting at the bottom
    assert run.identification.chosen_by == ("anchor" if k == 0 else "pose")
    assert run.identification.mapping[1 + k] == "link_1"
    assert run.walk.distance_m >= run.robot_length_m  # one diameter, 0.296 m
    assert not run.walk.tipped
