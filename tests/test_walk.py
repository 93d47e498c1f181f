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
SECONDS = 5.0  # the 20 s runs are in scripts/bench_gaits.py; thresholds scale with time
GAIT_SECONDS = 10.0  # long enough for the heading to mean something after the ramp-in
FULL = 20.0
CATALOG = cat.load_catalog()


@pytest.mark.parametrize("name", sorted(e.name for e in CATALOG))
def test_catalog_gait_moves_straight_without_tipping(name):
    spec = cat.find(CATALOG, name)
    run = pipeline.walk(spec.assembly, seconds=GAIT_SECONDS, catalog=CATALOG)
    assert run.identification.match == name
    w = run.walk
    # One robot length (the loop: its diameter) in 20 s, scaled to the shorter run.
    assert w.distance_m >= run.robot_length_m * GAIT_SECONDS / FULL
    assert w.heading_error_deg <= 20.0
    assert not w.tipped
    assert w.max_interpenetration_m < 0.001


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
    assert run.walk.distance_m == pytest.approx(ref.walk.distance_m, rel=0.05)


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


def test_unknown_configuration_exits_3_with_nearest_and_does_not_walk(tmp_path):
    q = shapes.quadruped()  # without its last leg (module 5, the last dock)
    odd = dataclasses.replace(q, modules=q.modules[:-1], docks=q.docks[:-1])
    path = tmp_path / "three_legs.json"
    odd.save(path)
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "assemble_and_walk.py"),
                        str(path), "--json"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    out = json.loads(r.stdout)
    assert out["identified"] is None
    assert out["nearest"][0][0] == "quadruped"
    assert "distance_m" not in out


def test_bad_name_exits_2(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "assemble_and_walk.py"),
                        "octopus"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.startswith("error: ")
