"""The recording of a scenario run, read back: events, latches, gaits, frames, discoveries."""


import pytest

from conro_mj.runs import scenario
from conro_mj.runs.record_scenario import record_scenario
from tests.readback import check_digest, rows


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    sc = scenario.from_dict({"robot": "quadruped", "seconds": 6.0,
                             "events": [{"at": 3.0, "undock": {"module": 9}}]})
    path = tmp_path_factory.mktemp("rec") / "drop.rrd"
    return record_scenario(sc, path), path


def test_events_and_latches_are_on_the_run_clock(recorded):
    out, path = recorded
    assert out.recording == str(path)
    (e,) = out.events
    events = rows(path, "/events", "TextLog:text", "sim_time", mono=True)
    assert [t for t, _ in events] == pytest.approx([3.0, e.detected_s, e.rediscovered_s],
                                                   abs=1e-6)
    assert "re-discovered, now an unknown shape (synthesized gait)" in events[-1][1]
    latch = rows(path, "/latches/m9", "Scalars:scalars", "sim_time")
    assert [(round(t, 6), v[0]) for t, v in latch] == [(0.0, 1.0), (3.0, 0.0)]
    held = rows(path, "/latches/m2", "Scalars:scalars", "sim_time")  # rear spine into front
    assert [v[0] for _, v in held] == [1.0, 1.0]
    free = rows(path, "/latches/m7", "Scalars:scalars", "sim_time")  # the front's port 1 free
    assert [v[0] for _, v in free] == [0.0, 0.0]


def test_each_discovery_leaves_its_matrices_and_the_gaits_their_names(recorded):
    out, path = recorded
    c1 = rows(path, "/discovery/C1", "Image:buffer", "sim_time")
    assert [t for t, _ in c1] == pytest.approx([r.finished_s for r in out.rediscoveries],
                                               abs=1e-6)
    assert len(c1) == 2 and len(c1[0][1][0]) != len(c1[1][1][0])  # 7 x 7 blocks, then 6 x 6
    gaits = rows(path, "/gait/running", "TextLog:text", "sim_time", mono=True)
    assert [g.split(":")[0] for _, g in gaits] == ["quadruped", "unknown shape"]
    frames = rows(path, "/firmware/frames", "TextLog:text", "sim_time", mono=True)
    kinds = {f.split()[0] for _, f in frames}
    assert {"GetId", "IdReply", "GetAdjList", "AdjList", "Changed"} <= kinds
    assert all(0.0 <= t <= 6.0 for t, _ in frames)


def test_the_motion_follows_the_rebuilt_scene(recorded):
    out, path = recorded
    pos = rows(path, "/world/robot/m9/body", "Transform3D:translation", "sim_time")
    assert pos[-1][0] == pytest.approx(6.0, abs=0.05)  # logged past the event
    assert pos[0][0] < 3.0


def test_the_scenario_recording_is_unchanged(recorded):
    """Change detector: the `recorded` fixture, digested, equals the snapshot in
    tests/recording_digest.json (re-taken when a change is meant to alter the recording)."""
    check_digest(recorded[1], "quadruped_drops_leg")


def test_a_guided_approach_records_its_ir_strength(tmp_path):
    import dataclasses

    sc = dataclasses.replace(scenario.load_scenario("snake-closes-loop"), seconds=10.0)
    out = record_scenario(sc, tmp_path / "loop.rrd")
    (e,) = out.events
    assert e.ok
    strength = [(t, v[0]) for t, v in rows(tmp_path / "loop.rrd", "/docking/strength",
                                           "Scalars:scalars", "sim_time")]
    assert strength and all(e.at - 1e-6 <= t <= e.done_s + 1e-6 for t, _ in strength)
    # nothing heard while the snake lies straight; heard once the curl brings the faces close
    assert strength[0][1] == 0.0 and strength[-1][1] > 0.05
    latch = rows(tmp_path / "loop.rrd", "/latches/m6", "Scalars:scalars", "sim_time")
    assert [v[0] for _, v in latch] == [0.0, 1.0]
    assert latch[1][0] == pytest.approx(e.done_s, abs=1e-6)
