"""Rerun recordings read back with rerun.chunk.RrdReader; the mp4 clip read back with imageio."""

import dataclasses
from contextlib import nullcontext

import numpy as np
import pytest
from rerun.chunk import RrdReader

from conro_mj.control import catalog as cat
from conro_mj.physics.ir import HOST_ID, IRLinks
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.runs import pipeline, record, record_scene
from tests.readback import check_digest, content, entities, rows

SECONDS = 1.5
RATE = 25.0


@pytest.fixture(scope="module")
def catalog():
    return cat.load_catalog()


@pytest.fixture(scope="module")
def run(tmp_path_factory, catalog):
    """The paper's quadruped (branching discovery), recorded for SECONDS of gait."""
    path = tmp_path_factory.mktemp("rec") / "quadruped.rrd"
    walked, out = record.record_walk(cat.find(catalog, "quadruped").assembly, path, SECONDS,
                                     catalog=catalog, rate_hz=RATE)
    return walked, out


def test_expected_entities_exist(run):
    walked, path = run
    got = entities(path)
    robot = walked.sensed.robot
    want = {"/world", "/world/host", "/world/host_cable", "/world/com", "/world/com_path",
            "/discovery/messages", "/discovery/frames", "/discovery/graph", "/discovery/C1",
            "/discovery/C2", "/discovery/summary", "/identification", "/gait/speed",
            "/gait/power", "/gait/summary"}
    for m in robot.modules:
        want |= {f"/world/robot/m{m}/{seg}" for seg in mod.SEGMENTS}
        want.add(f"/world/robot/m{m}/body/label")
        want |= {f"/gait/{j}/m{m}/{w}" for j in mod.JOINTS for w in ("target", "measured")}
    want |= {f"/world/ir/{record_scene.link_name(a, b)}" for a, b in record_scene.ir_pairs(
        walked.sensed.links)}
    assert want <= got, sorted(want - got)
    assert len(record_scene.ir_pairs(walked.sensed.links)) == 5  # the quadruped's five docks
    mesh = rows(path, f"/world/robot/m{robot.assembly.ids[0]}/passive", "Mesh3D:vertex_positions")
    assert len(mesh) == 1 and len(mesh[0][1]) == len(record_scene.segment_meshes()["passive"][0])
    store = RrdReader(path).recordings()[0]
    assert store.recording_id == record.recording_id(robot.assembly, SECONDS,
                                                    extra=f"rate={RATE}|settle=None|friction=0.3")
    assert RrdReader(path).blueprints(), "the default blueprint is in the file"


def test_message_events_equal_the_discovery_message_count(run):
    walked, path = run
    d = walked.discovery
    msgs = rows(path, "/discovery/messages", "TextLog:text", "link_time", mono=True)
    frames = rows(path, "/discovery/frames", "TextLog:text", "link_time", mono=True)
    assert len(msgs) == d.messages == 49
    assert len(frames) == len(d.trace) == d.stats.frames
    assert len(frames) > len(msgs) + d.stats.acks  # probe repeats are frames, not messages
    texts = [t for _, t in msgs]
    asked = [t for t in texts if t.startswith("GETADJLIST")]
    assert len(asked) == len(d.order) - 1 and all("host ->" in t for t in asked)
    assert sum(t.startswith("ADJLIST") for t in texts) == len(d.order) - 1


def test_message_count_exact_under_loss_and_retries(tmp_path):
    """With 30 % loss, ARQ retransmissions and end-to-end repeats are frames; only what
    LinkStats.messages counts becomes a message event."""
    sensed = pipeline.sense(shapes.quadruped(), settle_s=0.3)
    d = pipeline.discover_links(sensed, loss=0.3, seed=1, trace=True)
    assert d.stats.link_retries > 0 and d.stats.lost > 0
    rec = record.Recorder(tmp_path / "lossy.rrd", recording_id="lossy")
    rec.start(sensed.sim, sensed.links)
    rec.log_discovery(d)
    path = rec.close()
    msgs = rows(path, "/discovery/messages", "TextLog:text", "link_time", mono=True)
    frames = rows(path, "/discovery/frames", "TextLog:level", "link_time", mono=True)
    assert len(msgs) == d.messages
    assert len(frames) == d.stats.frames
    assert sum(level == "WARN" for _, level in frames) == d.stats.lost
    arrows = sum(len(v) for e in entities(path) if e.startswith("/world/discovery/")
                 for _, v in rows(path, e, "Arrows3D:vectors", "link_time"))
    assert arrows == len(d.trace)  # one arrow per frame on the air


def test_transforms_cover_the_simulated_time(run):
    walked, path = run
    period = 1.0 / RATE
    end = walked.walk.seconds
    for m in walked.sensed.robot.modules:
        for seg in mod.SEGMENTS:
            t = [r[0] for r in rows(path, f"/world/robot/m{m}/{seg}", "Transform3D:translation",
                                    "sim_time")]
            assert t[0] <= period and t[-1] >= end - period, (m, seg, t[0], t[-1])
            assert np.max(np.diff(t)) <= period + 1e-6
            assert len(t) <= end * RATE + 3  # at the recording rate, not the control rate
            settled = rows(path, f"/world/robot/m{m}/{seg}", "Transform3D:translation",
                           "link_time")
            assert [r[0] for r in settled] == [0.0]  # the discovery timeline sees the robot


def test_final_graph_equals_the_discovered_adjacency(run):
    walked, path = run
    d = walked.discovery
    graph = rows(path, "/discovery/graph", "GraphEdges:edges", "link_time")
    nodes = rows(path, "/discovery/graph", "GraphNodes:node_ids", "link_time")
    want = set()
    for m, ids in d.adjacency.items():
        for n in ids:
            if n is not None:
                want.add(frozenset((str(m), str(n))))
    assert {frozenset((e["first"], e["second"])) for e in graph[-1][1]} == want
    assert nodes[-1][1] == [str(m) for m in d.order]
    grown = []  # nodes in order of first appearance: the DFS order
    for _, ids in nodes:
        grown += [n for n in ids if n not in grown]
    assert grown == [str(m) for m in d.order]
    assert len({tuple(n) for _, n in nodes}) == len(d.order)  # it grows one node at a time


def test_labels_carry_the_roles(run):
    walked, path = run
    mapping = walked.identification.mapping
    assert walked.identification.match == "quadruped"
    for m, role in mapping.items():
        at_start = rows(path, f"/world/robot/m{m}/body/label", "Points3D:labels", "sim_time")
        assert at_start == [(0.0, [f"{m} {role}"])]
        during = rows(path, f"/world/robot/m{m}/body/label", "Points3D:labels", "link_time")
        assert during[0] == (0.0, [str(m)])
    doc = rows(path, "/identification", "TextDocument:text", mono=True)[0][1]
    assert "quadruped" in doc and all(r in doc for r in mapping.values())


def test_ir_links_appear_and_vanish(tmp_path):
    """A link missing from one IR snapshot gets an empty row, then its strip again."""
    sensed = pipeline.sense(shapes.snake(3), settle_s=0.2)
    links = sensed.links
    (a, b) = record_scene.ir_pairs(links)[0]
    cut = IRLinks({k: v for k, v in links.peer.items() if k not in (a, b)}, 0.1)
    rec = record.Recorder(tmp_path / "ir.rrd", rate_hz=10.0)
    targets = {m: dict.fromkeys(mod.JOINTS, 0.0) for m in sensed.robot.modules}
    for t, snap in ((0.0, links), (0.05, links), (0.1, cut), (0.15, cut),
                    (0.2, dataclasses.replace(links, time=0.2))):
        rec.on_control(sensed.sim, t, targets, snap)
    path = rec.close()
    got = rows(path, f"/world/ir/{record_scene.link_name(a, b)}", "LineStrips3D:strips", "sim_time")
    assert [(t, len(s)) for t, s in got] == [(0.0, 1), (0.1, 0), (0.2, 1)]
    other = record_scene.ir_pairs(links)[1]
    kept = rows(path, f"/world/ir/{record_scene.link_name(*other)}", "LineStrips3D:strips",
                "sim_time")
    assert all(len(s) == 1 for _, s in kept)
    assert HOST_ID not in {p[0] for pair in record_scene.ir_pairs(links) for p in pair}


@pytest.fixture(scope="module")
def snake3():
    return pipeline.sense(shapes.snake(3), settle_s=0.2)


@pytest.mark.parametrize("interrupted", [False, True], ids=["block ends", "Ctrl-C in it"])
def test_a_with_block_closes_the_recording(tmp_path, snake3, interrupted):
    """What on_control buffered (sent only by a flush) is in the file once the block ends,
    by its last line or by an exception; a second close does nothing."""
    targets = {m: dict.fromkeys(mod.JOINTS, 0.0) for m in snake3.robot.modules}
    with (pytest.raises(KeyboardInterrupt) if interrupted else nullcontext(),
          record.Recorder(tmp_path / "w.rrd", rate_hz=10.0) as rec):
        for t in (0.0, 0.1):
            rec.on_control(snake3.sim, t, targets, snake3.links)
        if interrupted:
            raise KeyboardInterrupt
    assert len(RrdReader(rec.path).recordings()) == 1
    moved = rows(rec.path, "/world/robot/m1/body", "Transform3D:translation", "sim_time")
    assert [t for t, _ in moved] == [0.0, 0.1]
    assert len(rows(rec.path, "/gait/power", "Scalars:scalars", "sim_time")) == 2
    assert rec.close() == rec.path


@pytest.mark.parametrize("interrupted", [False, True], ids=["block ends", "Ctrl-C in it"])
def test_a_with_block_finishes_the_clip(tmp_path, snake3, interrupted):
    """An mp4 is readable only once its writer is closed: the block's end closes it."""
    imageio = pytest.importorskip("imageio.v2")
    with (pytest.raises(KeyboardInterrupt) if interrupted else nullcontext(),
          record.Filmer(tmp_path / "f.mp4", width=32, height=24) as film):
        for t in (0.0, 0.05):  # 30 fps: a frame at 0 and one at 1/30 s
            film.on_control(snake3.sim, t)
        if interrupted:
            raise KeyboardInterrupt
    reader = imageio.get_reader(film.path)
    assert sum(1 for _ in reader) == 2  # (list() would ask len(), which is inf)
    reader.close()
    assert film.close() == film.path


def test_record_walk_takes_all_but_the_first_three_by_keyword(tmp_path, catalog):
    with pytest.raises(TypeError, match="positional"):
        record.record_walk(shapes.snake(3), tmp_path / "k.rrd", 1.0, catalog)
    assert not (tmp_path / "k.rrd").exists()


def test_unknown_robot_is_recorded_with_its_synthesized_gait(tmp_path, catalog):
    walked, path = record.record_walk(shapes.snake(3), tmp_path / "u.rrd", 1.0,
                                      catalog=catalog)
    assert walked.walk is not None and walked.gait_source == "synthesized"
    got = entities(path)
    assert "/world/robot/m1/body" in got and "/discovery/graph" in got
    assert any(e.startswith("/gait/yaw") for e in got)
    assert len(rows(path, "/discovery/messages", "TextLog:text", "link_time", mono=True)) == \
        walked.discovery.messages
    text = rows(path, "/identification", "TextDocument:text", mono=True)[0][1]
    assert "Unknown" in str(text) and "synthesized" in str(text)
    at_start = rows(path, "/world/robot/m1/body/label", "Points3D:labels", "sim_time")
    assert at_start == [(0.0, [f"1 {walked.mapping[1]}"])]


def test_unknown_robot_catalog_only_is_recorded_without_a_gait(tmp_path, catalog):
    walked, path = record.record_walk(shapes.snake(3), tmp_path / "u.rrd", 1.0,
                                      catalog=catalog, gait_source="catalog")
    assert walked.walk is None
    got = entities(path)
    assert "/world/robot/m1/body" in got
    assert not any(e.startswith("/gait/yaw") for e in got)
    assert "Unknown" in str(rows(path, "/identification", "TextDocument:text", mono=True)[0][1])


def test_recording_id_is_a_function_of_the_run():
    a, b = shapes.quadruped(), shapes.snake(3)
    assert record.recording_id(a, 2.0) == record.recording_id(shapes.quadruped(), 2.0)
    assert record.recording_id(a, 2.0) != record.recording_id(b, 2.0)
    assert record.recording_id(a, 2.0) != record.recording_id(a, 3.0)


def test_the_walk_recording_is_unchanged(run):
    """Change detector: the recording of the `run` fixture, digested, equals the snapshot in
    tests/recording_digest.json (re-taken when a change is meant to alter the recording)."""
    check_digest(run[1], "quadruped_walk")


def test_same_run_same_recorded_content(tmp_path, catalog):
    a = cat.find(catalog, "snake6").assembly
    _, p1 = record.record_walk(a, tmp_path / "a.rrd", 0.5, catalog=catalog)
    _, p2 = record.record_walk(a, tmp_path / "b.rrd", 0.5, catalog=catalog)
    assert content(p1) == content(p2)


def test_video_has_frames(tmp_path, catalog):
    imageio = pytest.importorskip("imageio.v2")
    walked, path = record.render_video(cat.find(catalog, "quadruped").assembly,
                                       tmp_path / "clip.mp4", 0.5, fps=30, width=64, height=48,
                                       catalog=catalog)
    assert path.exists() and path.stat().st_size > 0
    reader = imageio.get_reader(path)
    frames = [f for f in reader]
    reader.close()
    assert len(frames) == 15 and frames[0].shape == (48, 64, 3)
    assert np.ptp(np.asarray(frames[0], dtype=int)) > 0  # not a blank picture


def test_stl_reader_agrees_with_trimesh():
    """record.read_binary_stl (plain numpy, no mesh library during a run) against trimesh."""
    import trimesh

    from conro_mj.robot.model import ASSETS_DIR

    for seg in mod.SEGMENTS:
        ref = trimesh.load(ASSETS_DIR / f"{seg}.stl", force="mesh")
        v, f, n = record_scene.read_binary_stl(ASSETS_DIR / f"{seg}.stl")
        assert len(v) == len(ref.vertices) and len(f) == len(ref.faces)
        order = np.lexsort(v.T[::-1])
        ref_order = np.lexsort(np.asarray(ref.vertices).T[::-1])
        np.testing.assert_allclose(v[order], ref.vertices[ref_order], atol=1e-6)
        dots = (n[order] * ref.vertex_normals[ref_order]).sum(axis=1)
        assert dots.min() > 0.5 and np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
