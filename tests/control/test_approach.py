"""Crawling face first to a module of another robot (control/approach.py)."""

import dataclasses
import math

import numpy as np
import pytest

from conro_mj.control import approach, merge_dock
from conro_mj.control import catalog as cat
from conro_mj.robot import geometry, shapes
from conro_mj.robot.assembly import Spare
from conro_mj.runs import pipeline
from conro_mj.runs.world import World


@pytest.fixture(scope="module")
def snake8():
    return cat.find(cat.load_catalog(), "snake8")


def _drawn_back(seed=0, spare_at=(0.0, 1.5, 0.02)):
    world = World(dataclasses.replace(shapes.snake(8), spare=(Spare(20, spare_at),)), seed, None)
    arm = merge_dock.arm_of(pipeline.discover(shapes.snake(8)).configuration(), 8)
    body = world.merge_body(arm, seed)
    merge_dock.draw_back(arm, body)
    return world, arm, body


def _face(world):
    return world.sim.module_pose(8) @ geometry.face_pose(1)


def test_the_crawl_is_chosen_from_the_structure(snake8):
    world, arm, body = _drawn_back()
    crawl = approach.crawl_of(arm, snake8.gait, snake8.roles, body.angles())
    assert crawl.steer == (1, 2, 3, 4, 5)  # every yaw off the arm
    assert crawl.along[0] == 6  # the arm's base
    # the catalog's gait runs tail first: the crawl plays it backwards
    phases = {r: w["pitch"].phase for r, w in crawl.gait.roles.items()}
    assert phases["segment_7"] == pytest.approx((-snake8.gait.roles["segment_7"]["pitch"].phase)
                                                % 1.0)


def test_the_crawl_carries_the_face_forwards_and_turns_the_way_it_was_told(snake8):
    moved = {}
    for turn in (-1, 0, 1):
        world, arm, body = _drawn_back()
        crawl = approach.crawl_of(arm, snake8.gait, snake8.roles, body.angles())
        c = approach.Crawler(arm, body, crawl, 60.0)
        start, heading = _face(world), c.heading()
        c.go(6.0, heading + math.radians(20) * turn)
        rel = np.linalg.inv(start) @ _face(world)
        moved[turn] = (rel[0, 3], math.degrees(math.atan2(rel[1, 0], rel[0, 0])))
    assert moved[0][0] > 0.04  # 6 cycles: 84 mm measured
    assert moved[1][1] > moved[0][1] + 5 and moved[-1][1] < moved[0][1] - 5, moved


def test_a_face_off_the_gaits_line_is_refused(snake8):
    config = pipeline.discover(shapes.snake(8)).configuration()
    arm = merge_dock.arm_of(config, 8)
    straight = {m: (0.0, 0.0) for m in config.modules}
    # judged with the arm in its bend, which turns the face 20 degrees off the chain's line
    for turn, refused in ((0.0, False), (25.0, False), (-25.0, True), (90.0, True),
                          (180.0, False)):
        gait = dataclasses.replace(snake8.gait, heading_deg=snake8.gait.heading_deg + turn)
        if refused:
            with pytest.raises(ValueError, match="off the line the host's gait travels along"):
                approach.crawl_of(arm, gait, snake8.roles, straight)
        else:
            approach.crawl_of(arm, gait, snake8.roles, straight)
    with pytest.raises(ValueError, match="no heading"):
        approach.crawl_of(arm, dataclasses.replace(snake8.gait, rolls=True), snake8.roles,
                          straight)


def test_a_crawl_whose_yaws_cannot_turn_the_face_is_refused():
    """The hexapod's spine end: the yaws off its arm swing legs, not the spine's line."""
    spec = cat.find(cat.load_catalog(), "hexapod")
    config = pipeline.discover(spec.assembly).configuration()
    arm = merge_dock.arm_of(config, 3)
    with pytest.raises(ValueError, match="the crawl cannot be steered"):
        approach.crawl_of(arm, spec.gait, spec.roles, spec.assembly.joint_angles())


def test_nothing_in_range_is_searched_for_then_given_up(snake8):
    world, arm, body = _drawn_back(spare_at=(0.0, 1.5, 0.02))
    crawl = approach.crawl_of(arm, snake8.gait, snake8.roles, body.angles())
    start = _face(world)
    result = approach.approach(arm, body, crawl)
    assert not result.ready and "nothing heard" in result.reason
    travelled = np.linalg.norm(_face(world)[:2, 3] - start[:2, 3])
    assert travelled > 0.3, travelled  # it searched: crawled on, looking


def test_a_module_ahead_is_reached_and_docked(snake8):
    world, arm, body = _drawn_back()
    head = _face(world)
    face = head @ geometry.transform(None, [0.07, 0.0, 0.0]) @ geometry.transform(
        geometry.rot_z(math.pi))
    world.sim.place_free_module(20, face @ np.linalg.inv(geometry.face_pose(3)))
    crawl = approach.crawl_of(arm, snake8.gait, snake8.roles, body.angles())
    found = approach.approach(arm, body, crawl)
    assert found.ready and found.fixes, found.reason
    docked = merge_dock.merge_dock(arm, body)
    assert docked.latched, docked.reason
