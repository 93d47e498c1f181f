"""Discovery through the simulated IR layer: the paper's Fig. 9, random robots, plan diffs."""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conro_mj.physics.ir import HOST_ID, HOST_PORT
from conro_mj.physics.sim import Sim
from conro_mj.physics.validity import VALIDITY_KEYS
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Host, Spare, from_dict
from conro_mj.robot.model import build_model
from conro_mj.runs import pipeline
from tests.paper import FIG9_C1, FIG9_C2, FIG9_ORDER
from tests.strategies import random_trees


def test_fig9_through_mujoco_equals_the_paper():
    result = pipeline.discover(shapes.quadruped())
    assert result.order == FIG9_ORDER
    np.testing.assert_array_equal(result.C1, FIG9_C1)
    np.testing.assert_array_equal(result.C2, FIG9_C2)
    assert result.complete and result.differences == []


def permutation_between(order_a, order_b):
    """Q with Q C_a Q^T = C_b, for module lists order_a, order_b (4 rows per module)."""
    n = len(order_a)
    q = np.zeros((4 * n, 4 * n), dtype=int)
    for i, m in enumerate(order_b):
        j = order_a.index(m)
        q[4 * i:4 * i + 4, 4 * j:4 * j + 4] = np.eye(4, dtype=int)
    return q


def reachable(assembly) -> set[int]:
    """The modules the host can reach: its module's component over belly-down docks (a
    belly-up dock has no IR link: the emitters meet)."""
    near: dict[int, set[int]] = {m: set() for m in assembly.ids}
    for d in assembly.docks:
        if d.orientation == "belly-down":
            near[d.active].add(d.passive)
            near[d.passive].add(d.active)
    seen, todo = set(), [assembly.host.module]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += near[m]
    return seen


def linked_adjacency(assembly, reached: set[int]) -> dict:
    """What discovery should report for the reached modules: the plan's port lists with
    belly-up docks left out, plus the host cable."""
    ports = {m: [None] * 4 for m in reached}
    for d in assembly.docks:
        if d.orientation == "belly-down" and d.active in reached:
            ports[d.active][0], ports[d.passive][d.port - 1] = d.passive, d.active
    ports[assembly.host.module][assembly.host.port - 1] = HOST_ID
    return ports


@settings(max_examples=14, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(random_trees(max_modules=10, orientations=True), st.sampled_from([0.0, 180.0]),
       st.data())
def test_random_robots_discovered_through_ir_equal_the_plan(assembly, roll, data):
    """Random trees with belly-up docks, some lying on their backs, through MuJoCo and the
    IR layer: discovery finds exactly the modules reachable over belly-down docks, with the
    plan's port lists, and names each belly-up dock as the flipped module it is."""
    assembly = dataclasses.replace(assembly, euler_deg=(roll, 0.0, 0.0))
    sensed = pipeline.sense(assembly, settle_s=0.2)
    result = pipeline.discover_links(sensed)
    reached = reachable(assembly)
    assert set(result.order[1:]) == reached
    assert result.complete == (reached == set(assembly.ids))
    assert result.not_reached == sorted(set(assembly.ids) - reached)
    assert {m: result.adjacency[m] for m in reached} == linked_adjacency(assembly, reached)
    for d in assembly.docks:
        if d.orientation == "belly-up" and d.passive in reached:
            assert (f"module {d.active} docked to module {d.passive} port {d.port} is not seen "
                    "(flipped module: IR emitters meet)") in result.differences
    used = ({(d.active, mod.ACTIVE_PORT) for d in assembly.docks}
            | {(d.passive, d.port) for d in assembly.docks})
    free = [(m, p) for m in sorted(reached) for p in mod.PORTS if (m, p) not in used]
    other = data.draw(st.sampled_from(free))
    moved = dataclasses.replace(assembly, host=Host(*other))
    sensed2 = pipeline.Sensed(sensed.robot, sensed.sim, dataclasses.replace(
        sensed.links, peer={k: v for k, v in sensed.links.peer.items()
                            if HOST_ID not in (k[0], v[0])} | {other: (HOST_ID, HOST_PORT),
                                                               (HOST_ID, HOST_PORT): other}))
    sensed2.robot = dataclasses.replace(sensed.robot, assembly=moved)
    result2 = pipeline.discover_links(sensed2)
    q = permutation_between(result.order[1:], result2.order[1:])
    np.testing.assert_array_equal(q @ result.C2 @ q.T, result2.C2)


def test_flipped_module_is_reported_against_the_plan():
    d = shapes.quadruped().to_json()
    d["docks"][1]["orientation"] = "belly-up"  # module 3 on port 2 of module 7
    result = pipeline.discover(from_dict(d))
    assert 3 not in result.order
    assert result.differences == [
        "module 3 docked to module 7 port 2 is not seen (flipped module: IR emitters meet)",
        "module 3 of the plan is not discovered (flipped module: IR emitters meet)"]
    assert not result.complete and result.not_reached == [3]


def test_a_second_robot_of_the_scene_is_reported_as_off_the_hosts_robot():
    from conro_mj.sense.discovery import OFF_ROBOT, UNREACHABLE

    scene = from_dict({"modules": [{"id": 1}, {"id": 2}, {"id": 3}, {"id": 4}],
                       "docks": [{"active": 2, "passive": 1, "port": 3},
                                 {"active": 4, "passive": 3, "port": 3}],
                       "host": {"module": 3, "port": 2}})
    result = pipeline.discover(scene)
    assert result.order == [0, 3, 4]
    assert result.differences == [
        f"module 2 docked to module 1 port 3 is not seen ({OFF_ROBOT})",
        f"module 1 of the plan is not discovered ({OFF_ROBOT})",
        f"module 2 of the plan is not discovered ({OFF_ROBOT})"]
    assert not any(UNREACHABLE in line for line in result.differences)


def test_a_robot_without_host_is_incomplete_and_cannot_be_identified_or_walked(tmp_path,
                                                                               capsys):
    import json

    import pytest

    from conro_mj import cli
    from conro_mj.errors import InputError

    q = dataclasses.replace(shapes.quadruped(), host=None)
    result = pipeline.discover(q, settle_s=0.2)
    assert not result.complete and result.order == [0]
    assert result.not_reached == sorted(q.ids)
    assert all("no host cable" in line for line in result.differences)
    with pytest.raises(InputError, match="no host cable: nothing can be discovered"):
        pipeline.identify(q)
    path = tmp_path / "nohost.json"
    q.save(path)
    for cmd in (["identify", str(path)], ["walk", str(path), "--no-record"]):
        assert cli.main(cmd) == 2
        assert capsys.readouterr().err.strip().endswith(
            "no host cable: nothing can be discovered")
    assert cli.main(["discover", str(path), "--json"]) == 0  # discover reports it honestly
    out = json.loads(capsys.readouterr().out)
    assert out["complete"] is False and out["not_reached"] == sorted(q.ids)


def test_discover_prints_retries_and_probes_apart(capsys):
    from conro_mj import cli

    assert cli.main(["discover", "quadruped"]) == 0
    out = capsys.readouterr().out
    assert "0 retries after lost frames, 260 probes of free ports" in out
    assert "complete: True" in out


def test_spare_module_aligned_with_a_free_port_is_taken_for_a_docked_one():
    base = shapes.snake(2)
    sim = Sim(build_model(base))
    pose = sim.module_pose(2)
    gap = 0.004
    spare = Spare(12, tuple((pose[:3, 3] + pose[:3, 0] * (0.108 + gap)).tolist()))
    result = pipeline.discover(dataclasses.replace(base, spare=(spare,)))
    assert result.order == [0, 1, 2, 12]
    assert result.adjacency[2][0] == 12
    assert any("module 12" in line and "spare" in line for line in result.differences)


def test_discovery_is_repeatable_with_loss_and_seed():
    a = pipeline.discover(shapes.hexapod(), loss=0.3, seed=5)
    b = pipeline.discover(shapes.hexapod(), loss=0.3, seed=5)
    clean = pipeline.discover(shapes.hexapod())
    assert (a.messages, a.retries, a.link_time_s) == (b.messages, b.retries, b.link_time_s)
    assert a.order == clean.order and np.array_equal(a.C1, clean.C1)
    assert a.retries > clean.retries


def test_package_level_discover_and_identify():
    import conro_mj

    q = shapes.quadruped()
    found = conro_mj.discover(q)
    assert isinstance(found, conro_mj.DiscoveryResult) and found.complete
    by_result = conro_mj.identify(found)
    by_matrix = conro_mj.identify(found.C2)
    by_assembly = conro_mj.identify(q)
    assert by_result.match == by_matrix.match == by_assembly.match == "quadruped"
    assert by_result.mapping == by_assembly.mapping
    assert by_result.mapping[7] == "spine_front"


def test_discovery_anchors_the_configuration_where_the_host_cable_is():
    """The module that answered on the host cable and its port, read off C1 (no plan)."""
    for host in [(1, 2), (5, 4)]:
        result = pipeline.discover(shapes.loop(6, host=host))
        assert result.anchor() == host
        assert result.configuration().anchor == host
    assert pipeline.discover(shapes.quadruped()).configuration().anchor == (2, 3)


def test_tilt_readings_are_gravity_in_each_module_frame():
    """A ring resting on module 1: module 1 reads straight down, module 4 (opposite, upside
    down) straight up in its own frame."""
    sensed = pipeline.sense(shapes.loop(6), settle_s=0.5)
    assert set(sensed.down) == set(range(1, 7))
    np.testing.assert_allclose(sensed.down[1], (0, 0, -1), atol=0.02)
    np.testing.assert_allclose(sensed.down[4], (0, 0, 1), atol=0.02)


# --- the run's result as the main command prints it -------------------------------------------

# The walk's figures, left out when nothing walked (unknown shape, catalog only).
WALK_KEYS = {"distance_m", "displacement_m", "speed_mps", "seconds", "tipped",
             "cost_of_transport", "heading_error_deg", "mean_power_w", "robot_length_m",
             *VALIDITY_KEYS}


def readme_walk_json_keys() -> set[str]:
    """The keys docs/commands.md's `--json` bullet (the main command's options) documents:
    the names it writes in backticks, and those its prose calls heading error, power, the discovery
    summary and the recording path. `video` (the --video clip, null without) is printed too,
    though the bullet does not name it."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "commands.md").read_text()
    bullet = text[text.index("- `--json` prints one JSON object"):].split("\n- ")[0]
    named = set(re.findall(r"`(\w+)`", bullet))
    return named | {"heading_error_deg", "mean_power_w", "discovery", "recording", "video"}


def walked_snake6():
    return pipeline.walk(shapes.snake(6), seconds=0.5, settle_s=0.3)


def test_walk_json_has_exactly_the_keys_the_readme_documents():
    data = walked_snake6().to_json()
    assert set(data) == readme_walk_json_keys()
    assert WALK_KEYS <= set(data) and data["friction"] == 0.3
    assert data["recording"] is None and data["video"] is None
    unknown = pipeline.walk(shapes.snake(5), seconds=0.5, settle_s=0.3, gait_source="catalog")
    assert unknown.walk is None
    assert set(unknown.to_json()) == readme_walk_json_keys() - WALK_KEYS


def test_walk_json_carries_part_of_the_discovery_json_and_is_strict_json():
    import json

    run = walked_snake6()
    data = run.to_json()
    found = run.discovery.to_json()
    assert list(data["discovery"]) == list(pipeline.WALK_DISCOVERY_KEYS)
    assert {k: v for k, v in data["discovery"].items() if k != "link_time_s"} == {
        k: found[k] for k in pipeline.WALK_DISCOVERY_KEYS if k != "link_time_s"}
    assert data["discovery"]["link_time_s"] == round(found["link_time_s"], 4)
    assert json.loads(json.dumps(data, allow_nan=False)) == data
    assert data["mapping"] == {str(m): r for m, r in sorted(run.mapping.items())}


def test_the_walk_text_says_what_its_json_says():
    import re

    run = walked_snake6()
    run.recording, run.video = "runs/x.rrd", "clip.mp4"
    data, lines = run.to_json(), pipeline.summary_lines(run)
    d = data["discovery"]
    assert lines[0].startswith(f"discovered {len(d['order']) - 1} modules in DFS order "
                               f"{' '.join(map(str, d['order']))} ({d['messages']} messages")
    assert lines[1] == f"identified: {data['identified']} (" + ", ".join(
        f"{m}={r}" for m, r in data["mapping"].items()) + ")"
    walked = re.match(r"walked (\S+) m in (\S+) s: (\S+) m/s .* heading error (\S+) deg, "
                      r"tipped: (\w+)$", lines[2])
    for got, key, tol in zip(walked.groups()[:4], ("distance_m", "seconds", "speed_mps",
                                                   "heading_error_deg"), (1e-3, 0.1, 1e-3, 0.1),
                             strict=True):
        assert abs(float(got) - data[key]) <= tol
    assert walked.group(5) == str(data["tipped"])
    assert lines[3].startswith(f"mean mechanical power {data['mean_power_w']:.3f} W")
    physical = re.match(r"physical: (\w+) \(floor (\S+) mm, modules (\S+) mm, joints (\S+) "
                        r"deg past range, welds (\S+) mm / (\S+) deg\)$", lines[4])
    assert physical.group(1) == str(data["physical"])
    for got, key in zip(physical.groups()[1:], ("max_floor_penetration_mm",
                                                "max_module_penetration_mm",
                                                "max_joint_overshoot_deg", "max_weld_gap_mm",
                                                "max_weld_angle_deg"), strict=True):
        assert abs(float(got) - data[key]) <= 0.006
    assert lines[5:] == [f"recording: {data['recording']}  (open with: rerun "
                         f"{data['recording']})", f"video: {data['video']}"]


def test_the_text_of_an_unknown_shape_names_the_nearest_entries():
    run = pipeline.walk(shapes.snake(5), seconds=0.5, settle_s=0.3, gait_source="catalog")
    data, lines = run.to_json(), pipeline.summary_lines(run)
    assert data["identified"] is None and data["gait_source"] is None and data["mapping"] == {}
    near = ", ".join(f"{n} ({s:.2f})" for n, s in data["nearest"])
    assert lines[1:] == [f"unknown configuration: the catalog has no gait for it; nearest "
                         f"entries: {near}"]
    run.recording = "runs/x.rrd"
    assert pipeline.summary_lines(run)[-1].startswith("recording (discovery only): runs/x.rrd")


@pytest.mark.parametrize("seconds", [-1.0, 0.0, float("nan"), "5"])
def test_a_walk_of_no_positive_finite_duration_is_an_input_error(seconds):
    from conro_mj.errors import InputError

    with pytest.raises(InputError, match="a walk's seconds must be a positive finite number"):
        pipeline.walk(shapes.snake(2), seconds=seconds)


def test_a_listener_to_the_links_changes_nothing_in_the_walk():
    """The links are computed only for a listener (a recording); the IR layer reads the
    state and writes nothing, so the walk is the same to the bit either way."""
    heard = []
    quiet = pipeline.walk(shapes.quadruped(), seconds=1.0, settle_s=0.3).walk
    told = pipeline.walk(shapes.quadruped(), seconds=1.0, settle_s=0.3,
                         on_control=lambda sim, t, targets, links: heard.append(links)).walk
    assert len(heard) == 50 and heard[-1].pairs()  # every control period, links in it
    assert told.distance_m == quiet.distance_m and (told.com_path == quiet.com_path).all()
