"""Locating a free module by IR (control/locate.py) and docking onto it (control/merge_dock.py)."""

import dataclasses
import math

import numpy as np
import pytest

from conro_mj.control import locate, merge_dock
from conro_mj.physics import latches
from conro_mj.robot import geometry, shapes
from conro_mj.robot import module as mod
from conro_mj.robot.assembly import Spare
from conro_mj.runs import pipeline
from conro_mj.runs.world import World

HALF_TURN = geometry.transform(geometry.rot_z(math.pi))


def scan_faces(ys=(-0.015, -0.0075, 0.0, 0.0075, 0.015), turns_deg=(-24, -12, 0, 12, 24)):
    """Receiver face frames of a 5 x 5 scan about the origin, facing +x."""
    return [geometry.transform(geometry.rot_z(math.radians(t)), [0.0, y, 0.0])
            for y in ys for t in turns_deg]


def placed(rng, port=3):
    """A module whose face `port` lies 2-6 cm ahead of the origin, turned, facing back."""
    face = geometry.transform(geometry.rot_z(math.radians(rng.uniform(-20, 20))),
                              [rng.uniform(0.02, 0.06), rng.uniform(-0.015, 0.015), 0.0])
    face = face @ HALF_TURN
    pose = face @ np.linalg.inv(geometry.face_pose(port))
    return (pose[0, 3], pose[1, 3], math.atan2(pose[1, 0], pose[0, 0])), face


def face_error(fix, face):
    got = locate.facing_face(fix, np.eye(4))
    return (np.linalg.norm(got[:3, 3] - face[:3, 3]) * 1000,
            math.degrees(math.acos(np.clip(got[:3, 0] @ face[:3, 0], -1, 1))))


@pytest.mark.parametrize("quantised", [False, True])
def test_a_scan_locates_the_face_that_looks_at_the_receiver(quantised):
    rng = np.random.default_rng(3)
    faces = scan_faces()
    at, normals = locate.receivers(faces)
    worst = (0.0, 0.0)
    for port in (1, 2, 3, 4):  # every face looks alike; each is found where it is
        truth, face = placed(rng, port)
        s = locate.predict(np.array(truth), at, normals)[0]
        if quantised:  # a 10-bit ADC: IR_SENSE_FLOOR is one count
            s = np.round(s / mod.IR_SENSE_FLOOR) * mod.IR_SENSE_FLOOR
        assert (s > 0).sum() >= 5
        fix = locate.fit(faces, s, (0.08, 0.0), 0.06, 0.004)
        worst = np.maximum(worst, face_error(fix, face))
    limit = (3.0, 5.0) if quantised else (0.5, 0.5)  # the latch takes 3 mm and 5 degrees
    assert worst[0] < limit[0] and worst[1] < limit[1], worst


def test_the_model_is_what_the_simulated_receiver_reads():
    assembly = dataclasses.replace(shapes.snake(4), spare=(Spare(20, (0.0, 0.5, 0.02)),))
    world = World(assembly, 0, None)
    sim = world.sim
    head = sim.module_pose(4) @ geometry.face_pose(mod.ACTIVE_PORT)
    face = head @ geometry.transform(geometry.rot_z(0.2), [0.03, 0.004, 0.0]) @ HALF_TURN
    sim.place_free_module(20, face @ np.linalg.inv(geometry.face_pose(3)))
    target = sim.module_pose(20)
    pose = (target[0, 3], target[1, 3], math.atan2(target[1, 0], target[0, 0]))
    receiver = sim.robot.modules[4].receiver_site[mod.ACTIVE_PORT]
    # the model's receiver frame is the face's, lifted to the module's height (z = 0 there)
    lift = geometry.transform(None, [0.0, 0.0, -target[2, 3]])
    at, normals = locate.receivers([lift @ sim.module_pose(4) @ geometry.face_pose(1)])
    assert np.allclose(at[0] - lift[:3, 3], sim.data.site_xpos[receiver], atol=1e-6)
    want = world.heard_by(4)
    assert want > 0.01
    assert locate.predict(np.array(pose), at, normals)[0, 0] == pytest.approx(want, rel=0.03)


def test_fit_refuses_readings_that_do_not_match_the_poses():
    with pytest.raises(ValueError, match="readings"):
        locate.fit(scan_faces(), [0.1, 0.2], (0.08, 0.0), 0.02, 0.004)


def test_the_arm_is_the_head_and_the_two_behind_it_hung_from_the_far_end():
    config = pipeline.discover(shapes.snake(8)).configuration()
    arm = merge_dock.arm_of(config, 8)
    assert arm.joints == ((8, "yaw"), (7, "yaw"), (6, "yaw"))
    assert arm.reference == 1
    with pytest.raises(ValueError, match="docked already"):
        merge_dock.arm_of(config, 3)
    with pytest.raises(ValueError, match="not in the host"):
        merge_dock.arm_of(config, 99)
    with pytest.raises(ValueError, match="modules behind it"):
        merge_dock.arm_of(pipeline.discover(shapes.snake(3)).configuration(), 3)


def merge_scene(gap, side, turn_deg, port=3):
    """An 8-snake with its head drawn back and a free module ahead of it: (world, arm, body)."""
    assembly = dataclasses.replace(shapes.snake(8), spare=(Spare(20, (0.0, 0.5, 0.02)),))
    world = World(assembly, 0, None)
    arm = merge_dock.arm_of(pipeline.discover(shapes.snake(8)).configuration(), 8)
    body = world.merge_body(arm, seed=0)
    merge_dock.draw_back(arm, body)
    head = world.sim.module_pose(8) @ geometry.face_pose(mod.ACTIVE_PORT)
    face = head @ geometry.transform(geometry.rot_z(math.radians(turn_deg)),
                                     [gap, side, 0.0]) @ HALF_TURN
    world.sim.place_free_module(20, face @ np.linalg.inv(geometry.face_pose(port)))
    return world, arm, body


def test_a_snake_docks_onto_a_module_it_located_by_ir():
    world, arm, body = merge_scene(0.027, 0.007, 1.7)
    result = merge_dock.merge_dock(arm, body)
    assert result.latched, result.reason
    assert result.readings >= 25 and len(result.fixes) == len(mod.MERGE_STAGES)
    assert latches.latch_tolerance(world.sim, 8, 20, 3, world.ir)[0]


def test_without_its_receiver_the_dock_finds_nothing_and_stays_clear():
    world, arm, body = merge_scene(0.027, 0.007, 1.7)
    deaf = dataclasses.replace(body, heard=lambda: 0.0)
    result = merge_dock.merge_dock(arm, deaf)
    assert not result.latched and result.reason == "nothing heard ahead of the face"
    centre, _, _ = latches.face_error(world.sim, 8, 20, 3)
    assert centre > 0.02  # it never went for the module


def test_a_dock_onto_an_active_face_fails_and_says_what_the_link_shows():
    """The four faces look alike by IR strength, so the dock may reach an active face,
    where no latch closes; the reason then says what the face's IR link shows."""
    world, arm, body = merge_scene(0.027, 0.007, 1.7, port=1)
    result = merge_dock.merge_dock(arm, body)
    assert not result.latched
    assert result.reason.startswith("pressed and swept without the latch closing: ")
    assert ("no IR link at the face" in result.reason
            or "module 20's port 1, an active face" in result.reason)
    assert latches.face_error(world.sim, 8, 20, 1)[0] < 0.015  # it reached that face
