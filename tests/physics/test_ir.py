"""The virtual IR layer: links from geometry only, with the paper's polarity rule."""

import dataclasses

import numpy as np

from conro_mj.physics.ir import HOST_ID, IRSensor
from conro_mj.physics.sim import Sim
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Assembly, Dock, Host, ModuleSpec, from_dict
from conro_mj.robot.model import build_model
from tests.scenes import hold_spare, spare_snake, with_plate


def robot_links(assembly, settle=0.0):
    robot = build_model(assembly)
    sim = Sim(robot)
    if settle:
        sim.settle(settle)
    return robot, sim, IRSensor(robot).links(sim.data)


def module_pairs(links):
    return [p for p in links.pairs() if p[0][0] != HOST_ID]


def planned_pairs(assembly, skip=()):
    return sorted(tuple(sorted(((d.active, 1), (d.passive, d.port))))
                  for d in assembly.docks if d.active not in skip)


def test_every_belly_down_dock_links_and_host_cable():
    for name in shapes.BUILDERS:
        a = shapes.BUILDERS[name]()
        _, _, links = robot_links(a, settle=0.5)
        assert module_pairs(links) == planned_pairs(a), name
        assert links.across(HOST_ID, 1) == (a.host.module, a.host.port)


def test_belly_up_module_on_belly_down_robot_does_not_link():
    d = shapes.quadruped().to_json()
    d["docks"][1]["orientation"] = "belly-up"  # leg 3 on module 7 turned over
    a = from_dict(d)
    _, _, links = robot_links(a)
    assert module_pairs(links) == planned_pairs(a, skip={3})
    assert links.across(3, 1) is None


def test_whole_robot_upside_down_links_normally():
    d = shapes.quadruped().to_json()
    d["euler_deg"] = [180, 0, 0]
    a = from_dict(d)
    _, sim, links = robot_links(a, settle=0.5)
    assert module_pairs(links) == planned_pairs(a)
    assert sim.module_pose(2)[2, 2] < -0.99  # really on its back


def test_all_docks_belly_up_alternate_and_do_not_link():
    a = Assembly((ModuleSpec(1), ModuleSpec(2), ModuleSpec(3)),
                 (Dock(1, 2, 3, "belly-up"), Dock(2, 3, 3, "belly-up")))
    _, _, links = robot_links(a)
    assert module_pairs(links) == []


def test_spare_aligned_a_few_mm_away_links_like_a_dock():
    robot = build_model(spare_snake())
    sim = Sim(robot)
    ir = IRSensor(robot)
    hold_spare(sim, gap=0.004)
    assert ir.links(sim.data).across(2, 1) == (12, 3)


def test_spare_moved_away_or_turned_does_not_link():
    robot = build_model(spare_snake())
    sim = Sim(robot)
    ir = IRSensor(robot)
    hold_spare(sim, gap=0.03)
    assert ir.links(sim.data).across(2, 1) is None
    hold_spare(sim, gap=0.004, yaw=np.radians(60))
    assert ir.links(sim.data).across(2, 1) is None
    hold_spare(sim, gap=0.004)  # and links again once aligned: links follow the state
    assert ir.links(sim.data).across(2, 1) == (12, 3)


def test_links_come_from_geometry_not_the_dock_list():
    a = shapes.hexapod()
    robot = build_model(a)
    sim = Sim(robot)
    truth = IRSensor(robot).links(sim.data)
    lying = dataclasses.replace(robot, assembly=dataclasses.replace(a, docks=()))
    assert IRSensor(lying).links(sim.data) == truth


def test_obstacle_between_faces_blocks_the_beam():
    robot = build_model(spare_snake())
    sim = Sim(robot)
    hold_spare(sim, gap=0.015)
    assert IRSensor(robot).links(sim.data).across(2, 1) == (12, 3)
    blocked, sim2 = with_plate(robot, sim, 0.0075)  # in the middle of the 15 mm gap
    assert IRSensor(blocked).links(sim2.data).across(2, 1) is None


def test_rate_limited_update_caches_between_periods():
    robot = build_model(shapes.snake(3))
    sim = Sim(robot)
    ir = IRSensor(robot, period=0.1)
    first = ir.update(sim.data)
    sim.run(0.05)
    assert ir.update(sim.data) is first and ir.calls == 1
    sim.run(0.06)
    assert ir.update(sim.data) is not first and ir.calls == 2


def test_host_cable_port_takes_no_ir_link():
    """The port with the host cable talks over the cable, even with a face aligned in front."""
    a = dataclasses.replace(spare_snake(), host=Host(2, 1))
    robot = build_model(a)
    sim = Sim(robot)
    hold_spare(sim, gap=0.004)
    links = IRSensor(robot).links(sim.data)
    assert links.across(2, 1) == (HOST_ID, 1)
    assert links.across(12, 3) is None
    assert all(links.across(*links.across(*p)) == p for p in links.peer)  # symmetric


def test_update_recomputes_after_a_reset():
    robot = build_model(shapes.snake(3))
    sim = Sim(robot)
    ir = IRSensor(robot, period=0.1)
    sim.run(0.5)
    ir.update(sim.data)
    sim.reset()
    ir.update(sim.data)
    assert ir.calls == 2


def test_spatial_hash_and_all_pairs_find_the_same_links(monkeypatch):
    """Small robots test every face pair; large ones hash faces into cells: same answer."""
    from conro_mj.physics import ir as ir_module

    a = shapes.hexapod()
    robot = build_model(a)
    sim = Sim(robot)
    sim.settle(0.3)
    small = IRSensor(robot).links(sim.data)
    monkeypatch.setattr(ir_module, "SMALL_ROBOT_FACES", 0)
    hashed = IRSensor(robot)
    assert hashed.links(sim.data) == small
    assert module_pairs(small) == planned_pairs(a)


def test_verlet_list_gives_the_links_of_a_fresh_search(monkeypatch):
    """One sensor kept along a motion (its neighbour list reused until a face has moved half
    the skin) finds exactly what a new sensor finds each time, also across a jump."""
    from conro_mj.physics import ir as ir_module

    robot = build_model(spare_snake())
    sim = Sim(robot)
    kept = IRSensor(robot)
    rebuilt = []
    real = kept._pairs_within
    monkeypatch.setattr(kept, "_pairs_within", lambda c, r: rebuilt.append(1) or real(c, r))
    seen = set()
    for k in range(41):  # the spare comes in from 30 cm to 4 mm in front of port 1
        gap = 0.30 - 0.0074 * k
        hold_spare(sim, gap, side=0.002 * np.sin(k))
        links = kept.links(sim.data)
        assert links == IRSensor(robot).links(sim.data)
        seen.add((12, 3) in links.peer)
    assert seen == {False, True}  # it linked on the way in
    assert 1 < len(rebuilt) < 41  # reused between rebuilds
    hold_spare(sim, 0.5)  # a jump: the list is rebuilt, the link gone
    assert kept.links(sim.data) == IRSensor(robot).links(sim.data)
    assert (12, 3) not in kept.links(sim.data).peer
    monkeypatch.setattr(ir_module, "SMALL_ROBOT_FACES", 0)  # the hashed build, the same
    hashed = IRSensor(robot)
    for gap in (0.12, 0.05, 0.004, 0.003):
        hold_spare(sim, gap)
        assert hashed.links(sim.data) == IRSensor(robot).links(sim.data)


def test_an_unpowered_module_is_dark_to_links_and_strengths():
    """From the cut on, its emitters send nothing and its receivers hear nothing: no link and
    no strength with it; links between modules with power are untouched."""
    sim = Sim(build_model(spare_snake()))
    hold_spare(sim, gap=0.004)  # spare 12 in front of module 2's active face
    ir = IRSensor(sim.robot, unpowered=sim.unpowered)
    lit, near = ir.links(sim.data), ir.strengths(sim.data)
    assert lit.across(2, 1) == (12, 3) and lit.across(1, 1) == (2, 3)  # the case can fail
    assert near[(2, 1)][(12, 3)] > 0 and near[(12, 3)][(2, 1)] > 0
    sim.cut_power(12)
    dark = ir.links(sim.data)
    assert dark.across(2, 1) is None and dark.across(12, 3) is None
    assert dark.across(1, 1) == (2, 3)  # between powered modules: as before
    heard = ir.strengths(sim.data)
    assert (12, 3) not in heard and all((12, p) not in h for h in heard.values() for p in
                                        range(1, 5))
    assert ir.strength(sim.data, (2, 1), (12, 3)) == 0.0
    assert ir.strength(sim.data, (12, 3), (2, 1)) == 0.0
    sim.cut_power(2)
    assert ir.links(sim.data).across(1, 1) is None
