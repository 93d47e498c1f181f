"""Latches opening and closing mid-run: state continuity, welds, refusals, several robots."""

import numpy as np
import pytest

from conro_mj.physics import latches
from conro_mj.physics.ir import IRLinks
from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.assembly import (
    Assembly,
    AssemblyError,
    Dock,
    ModuleSpec,
    Placement,
    from_dict,
    robots,
)
from conro_mj.robot.model import SCENE_GAP, build_model


def _moving_quadruped(ids=(2, 7, 3, 9, 1, 5)) -> Sim:
    sim = Sim(build_model(shapes.quadruped(ids, host=(ids[0], 3))))
    sim.run(0.3)
    rear, front, fl2, fl4, rl2, rl4 = ids
    sim.set_targets({front: {"yaw": 0.4}, fl4: {"pitch": -0.5}, rl2: {"pitch": 0.4}})
    sim.run(0.2)  # mid-motion: the servos are slewing
    return sim


def _state(sim) -> dict:
    return sim.segment_states()


def _assert_continuous(before: dict, after: dict) -> None:
    assert before.keys() == after.keys()
    moving = 0
    for k, (pos, vel) in before.items():
        assert np.linalg.norm(after[k][0] - pos) < 1e-4 * 1e-3, k  # 0.1 mm, by far
        speed = np.linalg.norm(vel)
        assert np.linalg.norm(after[k][1] - vel) <= 0.01 * speed + 1e-12, k
        moving += speed > 1e-3
    assert moving > 0  # the test would be empty at rest


def test_undock_keeps_every_segment_and_velocity():
    sim = _moving_quadruped()
    before = _state(sim)
    t = sim.time
    latches.open_latch(sim, 9)
    _assert_continuous(before, _state(sim))
    assert sim.time == t
    assert latches.latched(sim.robot) == {2, 3, 1, 5}
    assert 9 not in sim.robot.docked_ids and sorted(sim.robot.docked_ids) == [1, 2, 3, 5, 7]
    assert [t.root for t in sim.robot.layout.trees] == [sim.robot.root, 9]
    # the servo commands and targets came along
    h = sim.robot.modules[9]
    assert sim.targets()[h.actuator["pitch"]] == pytest.approx(-0.5)


def test_an_undocked_leg_parts_from_the_robot():
    sim = _moving_quadruped()
    latches.open_latch(sim, 9)
    before = latches.face_error(sim, 9, 7, 4)[0]
    # the front spine swings its girdle away and back: the loose leg stays behind
    for yaw in (-0.9, 0.9, -0.9):
        sim.set_targets({7: {"yaw": yaw}, 3: {"pitch": -0.6}})
        sim.run(0.4)
    assert before < 1e-6
    assert latches.face_error(sim, 9, 7, 4)[0] > 0.005


def test_a_latched_dock_holds_as_a_weld_and_keeps_the_state():
    sim = _moving_quadruped()
    latches.open_latch(sim, 9)
    before = _state(sim)
    edge = latches.close_latch(sim, 9, 7, 4)
    _assert_continuous(before, _state(sim))
    assert (edge.u, edge.port_u, edge.v, edge.port_v) == (9, 1, 7, 4)
    assert edge in sim.robot.layout.welds and sim.model.neq == 1
    assert 9 in latches.latched(sim.robot) and 9 in sim.robot.docked_ids
    for yaw in (-0.9, 0.9):
        sim.set_targets({7: {"yaw": yaw}})
        sim.run(0.4)
    assert latches.face_error(sim, 9, 7, 4)[0] < 0.001  # held, within a millimetre


def test_relabelled_robots_stay_identical_across_an_event():
    paths = []
    for ids in [(2, 7, 3, 9, 1, 5), (40, 11, 6, 23, 8, 17)]:
        sim = _moving_quadruped(ids)
        latches.open_latch(sim, ids[3])
        sim.run(0.3)
        paths.append((sim.com(), sim.data.qpos.copy()))
    assert np.array_equal(paths[0][0], paths[1][0])
    assert np.array_equal(paths[0][1], paths[1][1])


@pytest.mark.parametrize("args, fragment", [
    ((3, 7, 2), "latch is already closed"),
    ((2, 7, 3), "latch is already closed"),
    ((9, 7, 1), "is not a passive port"),
    ((9, 4, 2), "module 4 is not in the scene"),
])
def test_close_refusals(args, fragment):
    sim = _moving_quadruped()
    latches.open_latch(sim, 9)
    with pytest.raises(latches.LatchError, match=fragment):
        latches.close_latch(sim, *args)


def test_close_needs_the_faces_within_tolerance_and_linked():
    sim = _moving_quadruped()
    latches.open_latch(sim, 9)
    with pytest.raises(latches.LatchError, match="port 2 of module 7 is already docked"):
        latches.close_latch(sim, 9, 7, 2)
    with pytest.raises(latches.LatchError, match="latch tolerance"):
        latches.close_latch(sim, 9, 3, 3)  # the other front leg's free back face, far away
    class Blind:  # an IR layer that sees no link at all (emitters covered)
        def links(self, data):
            return IRLinks({})

    with pytest.raises(latches.LatchError, match="not linked"):
        latches.close_latch(sim, 9, 7, 4, sensor=Blind())
    with pytest.raises(latches.LatchError, match="already open"):
        latches.open_latch(sim, 9)


def test_cut_power_goes_limp_and_stays_limp_after_a_rebuild():
    sim = _moving_quadruped()
    shared = sim.robot.model
    sim.cut_power(3)
    assert sim.model is not shared  # the compiled robot is left as it was
    assert shared.actuator_gainprm[sim.robot.modules[3].actuator["yaw"], 0] == mod.SERVO_KP
    sim.run(0.1)
    for j in mod.JOINTS:
        assert sim.data.actuator_force[sim.robot.modules[3].actuator[j]] == 0.0
    latches.open_latch(sim, 9)
    sim.run(0.1)
    h = sim.robot.modules[3]
    assert all(sim.data.actuator_force[h.actuator[j]] == 0.0 for j in mod.JOINTS)
    assert any(sim.data.actuator_force[sim.robot.modules[7].actuator[j]] != 0.0
               for j in mod.JOINTS)


def test_a_scene_of_several_robots_builds_side_by_side():
    q = shapes.quadruped()
    s = shapes.snake(3, ids=[11, 12, 13], host=None)
    scene = Assembly(q.modules + s.modules, q.docks + s.docks, q.host)
    assert robots(scene) == [[2, 7, 3, 9, 1, 5], [11, 12, 13]]
    robot = build_model(scene)
    sim = Sim(robot)
    assert sorted(robot.docked_ids) == [1, 2, 3, 5, 7, 9]  # the host's robot
    assert [t.root for t in robot.layout.trees][0] == robot.root
    ys = {m: sim.box_corners([m])[..., 1] for m in robot.modules}
    gap = min(ys[m].min() for m in (11, 12, 13)) - max(ys[m].max() for m in q.ids)
    assert gap == pytest.approx(SCENE_GAP, abs=1e-9)
    sim.settle(1.0)
    assert sim.max_interpenetration() < 0.002


def test_only_one_robot_of_a_scene_takes_the_host_and_a_split_validates():
    q = shapes.quadruped()
    docks = tuple(d for d in q.docks if d.active != 9)
    split = Assembly(q.modules, docks, q.host)
    assert robots(split) == [[2, 7, 3, 1, 5], [9]]
    extra = Assembly(q.modules + (ModuleSpec(30),), q.docks + (Dock(30, 9, 3),), q.host)
    assert robots(extra)[0][-1] == 30


def _body_xy_heading(sim: Sim, modules) -> tuple[np.ndarray, float]:
    """Mean body position (x, y) of `modules` and the first one's x-axis heading (deg)."""
    b = [sim.robot.modules[m].body["body"] for m in modules]
    x = sim.data.xmat[b[0]].reshape(3, 3)[:, 0]
    return sim.data.xpos[b][:, :2].mean(axis=0), float(np.degrees(np.arctan2(x[1], x[0])))


@pytest.mark.parametrize("position, heading", [((0.3, 0.45), 90.0), ((-0.6, -0.2), -135.0)])
def test_a_placed_robot_lies_where_its_place_entry_puts_it(position, heading):
    q = shapes.quadruped()
    s = shapes.snake(3, ids=[11, 12, 13], host=None)
    alone = Sim(build_model(s))
    _, heading0 = _body_xy_heading(alone, [11, 12, 13])
    scene = Assembly(q.modules + s.modules, q.docks + s.docks, q.host,
                     place=(Placement(12, position, heading),))
    sim = Sim(build_model(scene))
    centre, turned = _body_xy_heading(sim, [11, 12, 13])
    np.testing.assert_allclose(centre, position, atol=1e-9)
    assert (turned - heading0 - heading + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-6)
    host_centre, _ = _body_xy_heading(sim, q.ids)
    np.testing.assert_allclose(host_centre, (0.0, 0.0), atol=1e-9)  # the host's stays put
    sim.settle(1.0)
    assert sim.max_interpenetration() < 0.002
    np.testing.assert_allclose(_body_xy_heading(sim, [11, 12, 13])[0], position, atol=0.005)


def test_placed_robots_that_overlap_another_are_refused_and_bad_entries_named():
    q = shapes.quadruped()
    s = shapes.snake(3, ids=[11, 12, 13], host=None)
    base = Assembly(q.modules + s.modules, q.docks + s.docks, q.host).to_json()
    with pytest.raises(AssemblyError, match="robot of module 11 overlaps the robot of module 2"):
        build_model(from_dict(base | {"place": [{"module": 13, "position": [0.05, 0.0]}]}))
    for place, what in [
            ([{"module": 7, "position": [1, 1]}], "place.0..module: module 7 is on the first"),
            ([{"module": 99, "position": [1, 1]}], "module 99 is not in modules"),
            ([{"module": 11, "position": [1, 1]}, {"module": 13, "position": [2, 2]}],
             r"module 13's robot is already placed by place\[0\]"),
            ([{"module": 11, "position": [1, 1, 0]}], r"position must be \[x, y\]"),
            ([{"module": 11, "position": [1e3, 1]}], "must lie within 100 m"),
            ([{"module": 11, "position": [1, 1], "turn": 3}], "turn")]:
        with pytest.raises(AssemblyError, match=what):
            from_dict(base | {"place": place})
    placed = from_dict(base | {"place": [{"module": 11, "position": [0.4, 0.5],
                                          "heading_deg": 30}]})
    assert from_dict(placed.to_json()) == placed


@pytest.mark.parametrize("pull_in_s", [mod.LATCH_PULL_IN_S, 0.0])
def test_a_latch_pulling_its_faces_in_is_not_a_weld_gap(pull_in_s, monkeypatch):
    """Closed 0.7 mm and 3 degrees off (within the latch's tolerance), the weld is held to
    the validity limits from when its faces meet; counted at once (no pull-in time) the
    closing itself reads as an open weld."""
    monkeypatch.setattr(mod, "LATCH_PULL_IN_S", pull_in_s)
    sim = _moving_quadruped()
    latches.open_latch(sim, 9)
    sim.run(0.03)
    centre, angle, _ = latches.face_error(sim, 9, 7, 4)
    assert 0.0005 < centre < mod.LATCH_CENTRE_TOL and 1.0 < angle < mod.LATCH_ANGLE_TOL_DEG
    latches.close_latch(sim, 9, 7, 4)
    sim.run(1.0)
    v = sim.validity()
    if pull_in_s > 0:
        assert v.max_weld_gap_mm < mod.MAX_WELD_GAP_MM and v.physical
    else:
        assert v.max_weld_gap_mm > 0.5 * centre * 1000 and not v.physical
