"""The whole pipeline walks every catalog robot; the mapping, not the IDs, drives the gait."""

import dataclasses
import json
import random
import subprocess
import sys
from pathlib import Path

import pytest

from conro_mj import catalog as cat
from conro_mj import pipeline, shapes
from conro_mj.assembly import from_dict
from conro_mj.gait import run_gait
from conro_mj.identification import identify

ROOT = Path(__file__).resolve().parent.parent
SECONDS = 5.0  # the relabelling check: equality needs no long run
FULL = 20.0  # the README table's run length (scripts/bench_gaits.py)
GUARD = 0.8  # each gait must keep at least this share of its README distance
CATALOG = cat.load_catalog()


def readme_table(marker: str = "at the default floor\nfriction 0.3:") -> dict[str, dict]:
    """The README's catalog table at the default friction: robot -> {column: text}."""
    text = (ROOT / "README.md").read_text()
    block = text[text.index(marker):].split("```")[1].strip().splitlines()
    head = block[0].split()
    return {row.split()[0]: dict(zip(head, row.split(), strict=True)) for row in block[1:]}


README = readme_table()


def test_readme_table_lists_every_catalog_robot():
    assert set(README) == {e.name for e in CATALOG}


@pytest.mark.parametrize("name", sorted(e.name for e in CATALOG))
def test_catalog_gait_keeps_its_readme_distance(name):
    """The whole pipeline over the README's 20 s: at least 80% of the README distance, so a
    gait that lost a fifth of its distance fails; no tipping, no interpenetration."""
    spec = cat.find(CATALOG, name)
    run = pipeline.walk(spec.assembly, seconds=FULL, catalog=CATALOG)
    assert run.identification.match == name
    w = run.walk
    assert w.distance_m >= GUARD * float(README[name]["distance_m"])
    # at the 0.3 floor the open-loop snakes drift (README: up to 36 deg); not more than 45
    assert w.heading_error_deg <= 45.0
    assert not w.tipped
    assert w.max_interpenetration_m < 0.001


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
    d = assembly.to_dict()
    d["modules"] = [{"id": new[m["id"]]} for m in d["modules"]]
    d["docks"] = [dict(k, active=new[k["active"]], passive=new[k["passive"]]) for k in d["docks"]]
    d["host"] = {"module": new[host[0]], "port": host[1]}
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
    # The body tree is built from structure alone, so the physics is bit for bit the same;
    # only the centre of mass, a sum over modules taken in ID order, may differ in rounding.
    assert run.walk.max_tilt_deg == ref.walk.max_tilt_deg
    assert run.walk.mean_power_w == ref.walk.mean_power_w
    assert abs(run.walk.com_path - ref.walk.com_path).max() < 1e-12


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
    assert out["distance_m"] > 0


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
