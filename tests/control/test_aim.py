"""Aiming a dock by the chain's kinematics: expectations from plane geometry (a regular
polygon closes) and from the simulated faces, not from the code under test."""

import dataclasses
import math

import numpy as np
import pytest

from conro_mj.control import aim, docking
from conro_mj.robot import shapes
from conro_mj.robot.configuration import BELLY_DOWN, BELLY_UP


def flat(n, yaw_deg, changed=None):
    """A belly-down n-snake's joint angles, every yaw `yaw_deg` (`changed`: module -> deg)."""
    return {m: (math.radians((changed or {}).get(m, yaw_deg)), 0.0) for m in range(1, n + 1)}


@pytest.mark.parametrize("n", [5, 6, 8, 10])
def test_a_regular_polygon_of_yaws_brings_the_head_onto_the_tail(n):
    """Every yaw bent 360/n: the snake's modules are the sides of a regular n-gon lying on the
    floor, so the head's active face meets the tail's end face as a dock would join them."""
    config = shapes.snake(n).configuration()
    gap = aim.face_gap(config, flat(n, 360.0 / n), n, 1, 3)
    assert np.linalg.norm(gap) < 1e-9
    short = aim.face_gap(config, flat(n, 360.0 / n - 5.0), n, 1, 3)
    assert np.linalg.norm(short[:3]) > 0.01  # 5 degrees short on every joint: open


def test_the_standoff_is_along_the_target_faces_normal():
    config = shapes.snake(6).configuration()
    gap = aim.face_gap(config, flat(6, 60.0), 6, 1, 3, standoff_m=0.02)
    # closed, but asked to stand 20 mm off: the face is 20 mm too far in, along the normal
    assert gap[:3] == pytest.approx([-0.02, 0.0, 0.0], abs=1e-9)
    assert np.linalg.norm(gap[3:]) < 1e-9


def test_solving_three_yaws_closes_a_curl_left_short():
    """The other yaws at 60 deg, the three nearest the head 8 deg short: the one planar
    solution for three joints in the floor's three degrees of freedom is the hexagon."""
    n, joints = 6, [(6, "yaw"), (5, "yaw"), (4, "yaw")]
    config = shapes.snake(n).configuration()
    angles, gap = aim.solve(config, flat(n, 60.0, {4: 52.0, 5: 52.0, 6: 52.0}), joints, 6, 1, 3)
    assert gap < 1e-4
    assert [math.degrees(angles[j]) for j in joints] == pytest.approx([60.0] * 3, abs=0.1)


def test_a_gap_out_of_reach_is_reported_not_hidden():
    """Two yaws cannot close a straight snake (their range is +-90 deg): the solution stays
    within the range and says how far it is left."""
    config = shapes.snake(6).configuration()
    angles, gap = aim.solve(config, flat(6, 0.0), [(6, "yaw"), (5, "yaw")], 6, 1, 3)
    assert gap > 0.1
    assert all(abs(a) <= math.radians(90.0) + 1e-9 for a in angles.values())


def test_targets_add_what_each_servo_misses():
    """At rest a servo holds its joint short of the target by its load; the correction adds
    that miss to the solved angle."""
    n, joints = 6, ((6, "yaw"), (5, "yaw"), (4, "yaw"))
    reported = flat(n, 60.0, {4: 52.0, 5: 52.0, 6: 52.0})
    a = aim.Aim(shapes.snake(n).configuration(), 6, 1, 3, joints, lambda: reported)
    commanded = {j: math.radians(54.0) for j in joints}  # each 2 deg more than reported
    targets, gap = a.targets(commanded, 0.0)
    assert [math.degrees(targets[j]) for j in joints] == pytest.approx([62.0] * 3, abs=0.1)


def test_a_module_that_does_not_report_leaves_nothing_to_aim_by():
    joints = ((6, "yaw"), (5, "yaw"), (4, "yaw"))
    reported = {m: a for m, a in flat(6, 60.0).items() if m != 3}  # module 3 fell silent
    a = aim.Aim(shapes.snake(6).configuration(), 6, 1, 3, joints, lambda: reported)
    targets, gap = a.targets({j: 1.0 for j in joints}, 0.0)
    assert targets == {} and gap == math.inf


def test_a_chain_with_a_module_turned_over_closes_belly_up():
    """Dock 3 -> 4 belly-up: modules 4-6 lie turned over, so bending the same way on the
    floor takes yaws of the other sign, and the head meets the tail turned over too."""
    c = shapes.snake(6).configuration()
    c = dataclasses.replace(c, connections=tuple(
        dataclasses.replace(x, orientation=BELLY_UP) if {x.a, x.b} == {3, 4} else x
        for x in c.connections))
    angles = flat(6, 60.0, {4: -60.0, 5: -60.0, 6: -60.0})
    assert np.linalg.norm(aim.face_gap(c, angles, 6, 1, 3)) < 1e-9
    assert aim.nearer_orientation(c, angles, 6, 1, 3) == BELLY_UP
    assert np.linalg.norm(aim.face_gap(c, angles, 6, 1, 3, orientation=BELLY_DOWN)) > 0.1


@pytest.mark.parametrize("active, target, port", [(6, 1, 3), (6, 1, 2), (4, 1, 3), (6, 3, 4)])
def test_the_gap_is_the_one_the_latch_measures_on_the_simulated_robot(active, target, port):
    """face_gap from the configuration and the simulated joints' angles against
    latches.face_error, which reads the faces' simulated poses (the latch's mechanics)."""
    from conro_mj.physics import latches
    from conro_mj.physics.sim import Sim
    from conro_mj.robot.model import build_model
    from conro_mj.runs.pipeline import perturb_start

    sim = Sim(build_model(shapes.snake(6, host=(1, 4))))
    perturb_start(sim, 3)
    sim.settle(0.3)
    sim.set_targets({m: {"yaw": math.radians(50.0 + 3 * m), "pitch": 0.0} for m in range(1, 7)})
    sim.run(1.0)
    gap = aim.face_gap(shapes.snake(6).configuration(), docking.angle_reader(sim, range(1, 7))(),
                       active, target, port)
    centre, angle, _ = latches.face_error(sim, active, target, port)
    assert np.linalg.norm(gap[:3]) == pytest.approx(centre, abs=1e-3)  # 1 mm: the welds give
    assert math.degrees(np.linalg.norm(gap[3:]) / aim.ANGLE_WEIGHT_M) == pytest.approx(
        angle, abs=0.5)


def test_no_targets_when_a_moved_module_is_silent_or_the_target_is_not_joined():
    joints = ((6, "yaw"), (5, "yaw"), (2, "yaw"))
    silent = {m: a for m, a in flat(6, 60.0).items() if m != 2}
    a = aim.Aim(shapes.snake(6).configuration(), 6, 4, 3, joints, lambda: silent)
    assert a.targets({j: 1.0 for j in joints}, 0.0) == ({}, math.inf)  # 2 is off the path
    apart = aim.Aim(shapes.snake(6).configuration(), 6, 99, 3, joints[:1], lambda: flat(6, 0.0))
    assert apart.targets({joints[0]: 0.0}, 0.0) == ({}, math.inf)
    with pytest.raises(ValueError, match="not joined"):
        aim.face_gap(shapes.snake(6).configuration(), flat(6, 0.0), 6, 99, 3)


def test_the_controller_sends_every_aimed_joint_of_a_module():
    """An aim moving both joints of one module: both reach the servos (a dict keyed by
    module once kept only the last)."""
    from conro_mj.physics.sim import Sim
    from conro_mj.robot.model import build_model

    class Both:
        joints = ((3, "yaw"), (3, "pitch"))

        def targets(self, commanded, standoff_m):
            return {(3, "yaw"): 0.2, (3, "pitch"): -0.1}, 0.0

    sim = Sim(build_model(shapes.snake(3)))
    params = docking.DockParams(timeout_s=0.5, aim_standoffs_m=(0.0,), aim_rounds=1)
    docking.dock(sim, [(2, "yaw")], lambda: (0.0, None), lambda: False, params, Both())
    h = sim.robot.modules[3]
    assert sim.targets()[h.actuator["yaw"]] == pytest.approx(0.2)
    assert sim.targets()[h.actuator["pitch"]] == pytest.approx(-0.1)
