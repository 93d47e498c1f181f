"""IR received strength, the latch tolerance and the IR-guided docking controller."""

import contextlib
import dataclasses
import math

import numpy as np
import pytest

from conro_mj.control import docking
from conro_mj.control.aim import Aim
from conro_mj.physics import latches
from conro_mj.physics.ir import IRSensor, strength_model
from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Spare
from conro_mj.robot.model import build_model
from conro_mj.runs.pipeline import perturb_start
from conro_mj.sense.discovery import run_discovery
from tests.scenes import hold_spare, spare_snake, with_plate
from tests.truth import hidden_truth


def heard(ir, sim):
    """Module 2's active face hearing the spare's end face."""
    return ir.strength(sim.data, (2, 1), (12, 3))


def test_strength_model_is_one_at_contact_and_zero_beyond_range_or_cone():
    assert strength_model(0.0, 1.0, 1.0) == pytest.approx(1.0)
    assert strength_model(mod.IR_SENSE_RANGE * 1.01, 1.0, 1.0) == 0.0
    off = math.cos(math.radians(mod.IR_SENSE_HALF_ANGLE_DEG + 1))
    assert strength_model(0.01, off, 1.0) == 0.0 and strength_model(0.01, 1.0, off) == 0.0
    half = math.cos(math.radians(30))  # the half-power half-angle of each cone
    assert strength_model(0.0, half, 1.0) == pytest.approx(0.5)
    assert strength_model(mod.IR_STRENGTH_NEAR, 1.0, 1.0) == pytest.approx(0.5)


def test_strength_falls_with_distance_and_with_angle():
    robot = build_model(spare_snake(host=None))
    sim = Sim(robot)
    ir = IRSensor(robot)
    readings = []
    for gap in (0.0005, 0.01, 0.03, 0.08, 0.12):
        hold_spare(sim, gap)
        readings.append(heard(ir, sim))
    assert readings[0] > 0.5
    assert all(a > b > 0 for a, b in zip(readings, readings[1:], strict=False))
    hold_spare(sim, 0.2)
    assert heard(ir, sim) == 0.0  # beyond the sensing range
    turned = []
    for deg in (0, 15, 30, 45):
        hold_spare(sim, 0.03, yaw=math.radians(deg))
        turned.append(heard(ir, sim))
    assert all(a > b for a, b in zip(turned, turned[1:], strict=False))
    hold_spare(sim, 0.03, yaw=math.radians(120))
    assert heard(ir, sim) == 0.0  # outside the cones
    hold_spare(sim, 0.01)
    both = ir.strengths(sim.data)
    assert both[(2, 1)][(12, 3)] == pytest.approx(heard(ir, sim))
    assert both[(12, 3)][(2, 1)] > 0  # and the other way round


def test_strength_is_zero_when_a_geom_stands_in_between():
    robot = build_model(spare_snake(host=None))
    sim = Sim(robot)
    hold_spare(sim, gap=0.03)
    assert heard(IRSensor(robot), sim) > 0.01
    blocked, sim2 = with_plate(robot, sim, 0.015)
    assert heard(IRSensor(blocked), sim2) == 0.0


def test_latch_tolerance_centre_angle_and_link():
    robot = build_model(spare_snake(host=None))
    sim = Sim(robot)
    ir = IRSensor(robot)
    hold_spare(sim, 0.001)
    ok, centre, angle = latches.latch_tolerance(sim, 2, 12, 3, ir)
    assert ok and centre == pytest.approx(1.0, abs=0.01) and angle < 0.01
    hold_spare(sim, 0.0)
    assert latches.latch_tolerance(sim, 2, 12, 3, ir)[0]
    hold_spare(sim, 0.0, side=0.004)  # 4 mm sideways: centre out of tolerance
    ok, centre, _ = latches.latch_tolerance(sim, 2, 12, 3, ir)
    assert not ok and centre == pytest.approx(4.0, abs=0.01)
    hold_spare(sim, 0.0, yaw=math.radians(8))  # turned 8 deg: angle out of tolerance
    ok, _, angle = latches.latch_tolerance(sim, 2, 12, 3, ir)
    assert not ok and angle == pytest.approx(8.0, abs=0.01)
    hold_spare(sim, 0.0, yaw=math.radians(4))
    assert latches.latch_tolerance(sim, 2, 12, 3, ir)[0]
    assert not latches.latch_tolerance(sim, 2, 12, 2, ir)[0]  # another face of the spare


def curled_snake(n, seed, sloppy_deg=0.0):
    """A belly-down n-snake (host on the tail's side port 4), seeded start, curled; each
    curl target off by a seeded error of up to `sloppy_deg` either way."""
    robot = build_model(shapes.snake(n, host=(1, 4)))
    sim = Sim(robot)
    perturb_start(sim, seed)
    sim.settle(0.3)
    chain = list(range(1, n + 1))
    rng = np.random.default_rng([seed, 2])
    error = {m: float(rng.uniform(-sloppy_deg, sloppy_deg)) for m in chain}
    sim.set_targets(docking.curl_targets(chain, error_deg=error))
    sim.run(mod.CURL_SECONDS)
    return sim, IRSensor(robot), chain


@contextlib.contextmanager
def blind(sim):
    """The controller's view: no poses on the sim it gets, and the plan, layout, power and
    latch state hidden from all but the physics and the firmware (tests/truth.py)."""

    def no_pose(name):
        def read(*_):
            raise AssertionError(f"the docking controller read the pose (sim.{name})")
        return read

    for name in ("module_pose", "com", "box_corners", "tilt"):
        setattr(sim, name, no_pose(name))
    try:
        with hidden_truth():
            yield
    finally:
        for name in ("module_pose", "com", "box_corners", "tilt"):
            delattr(sim, name)


@pytest.mark.parametrize("seed", [0, 1])
def test_controller_docks_a_curled_six_snake_without_the_plan(seed):
    sim, ir, chain = curled_snake(6, seed)
    head, tail = chain[-1], chain[0]
    ok, centre, angle = latches.latch_tolerance(sim, head, tail, 3, ir)
    assert not ok and centre > 50  # the curl alone leaves the head short
    with blind(sim):
        result = docking.dock(sim, [(6, "yaw"), (5, "yaw"), (4, "yaw")],
                              docking.ir_reader(ir, sim, head, tail, 3),
                              lambda: latches.latch_tolerance(sim, head, tail, 3, ir)[0])
    assert result.ok, result.reason
    assert result.time_s < 8.0 and result.reason == ""
    ok, centre, angle = latches.latch_tolerance(sim, head, tail, 3, ir)
    assert ok and centre <= 3.0 and angle <= 5.0


@pytest.mark.parametrize("n, seed", [(7, 3), (8, 6)])
def test_a_sloppy_curl_is_aimed_by_the_discovered_kinematics_and_docks(n, seed):
    """Every curl target off by up to 5 deg: the head ends far from the tail and turned. The
    controller aims by the structure discovery found and the joints' reported angles, then
    climbs the IR strength: latched, within the tolerance, in about the aim's own time (a
    second more). A controller that holds still stays where the curl left it (asserted
    first); the IR search alone took 6.7 s here and failed in 20 s (measured once)."""
    sim, ir, chain = curled_snake(n, seed, sloppy_deg=5.0)
    head, tail = chain[-1], chain[0]
    ok, centre, angle = latches.latch_tolerance(sim, head, tail, 3, ir)
    assert not ok and centre > 50
    with blind(sim):
        found = run_discovery(ir.links(sim.data), chain)
        aiming = Aim(found.configuration(), head, tail, 3, tuple((m, "yaw") for m in chain),
                     docking.angle_reader(sim, chain))
        result = docking.dock(sim, [(m, "yaw") for m in chain[::-1][:3]],
                              docking.ir_reader(ir, sim, head, tail, 3),
                              lambda: latches.latch_tolerance(sim, head, tail, 3, ir)[0],
                              aim=aiming)
    assert result.ok, result.reason
    aiming_s = len(mod.DOCK_AIM_STANDOFFS_M) * mod.DOCK_AIM_ROUNDS * mod.DOCK_AIM_HOLD_S
    assert result.time_s < aiming_s + 1.0
    ok, centre, angle = latches.latch_tolerance(sim, head, tail, 3, ir)
    assert ok and centre <= 3.0 and angle <= 5.0


def test_target_out_of_reach_times_out_with_a_reason():
    a = dataclasses.replace(shapes.snake(6, host=(1, 4)), spare=(Spare(12, (0.6, 0.6, 0.02)),))
    robot = build_model(a)
    sim = Sim(robot)
    sim.settle(0.3)
    ir = IRSensor(robot)
    with blind(sim):
        result = docking.dock(sim, [(6, "yaw"), (5, "yaw"), (4, "yaw")],
                              docking.ir_reader(ir, sim, 6, 12, 3),
                              lambda: latches.latch_tolerance(sim, 6, 12, 3, ir)[0],
                              docking.DockParams(timeout_s=3.0))
    assert not result.ok
    assert result.time_s == pytest.approx(3.0, abs=0.2)
    assert "no IR signal" in result.reason


def test_standing_curl_then_ir_dock_on_pitch_joints_closes_a_standing_ring():
    """The curl that stands with 0.22 N*m servos (a 2L x L rectangle), then the controller
    on the pitch joints, blind to the plan: latched, the ring's plane upright."""
    robot = build_model(shapes.snake(6, host=(1, 4)))
    sim = Sim(robot)
    perturb_start(sim, 0)
    sim.settle(0.3)
    ir = IRSensor(robot)
    chain = list(range(1, 7))
    current = {k: 0.0 for k in chain}
    for seconds, goal in docking.standing_curl_stages(chain):
        current.update(goal)
        sim.set_targets({k: {"yaw": 0.0, "pitch": v} for k, v in current.items()})
        sim.run(seconds + 0.5)  # (steps at once here: the servos' slew limit ramps them)
    centres = np.array([sim.module_pose(k)[:3, 3] for k in chain])
    normal = np.linalg.svd(centres - centres.mean(axis=0))[2][2]
    assert abs(normal[2]) < 0.2  # the ring's plane is vertical: it stands
    assert sim.com()[2] > 0.05
    with blind(sim):
        result = docking.dock(sim, [(6, "pitch"), (5, "pitch"), (4, "pitch")],
                              docking.ir_reader(ir, sim, 6, 1, 3),
                              lambda: latches.latch_tolerance(sim, 6, 1, 3, ir)[0],
                              docking.DockParams(scan_deg=1.0, step_deg=1.0, timeout_s=8.0))
    assert result.ok, result.reason


def test_a_signal_heard_once_and_lost_for_good_ends_at_the_time_out():
    """Heard at the start, never again: the retrace finds nothing kept that hears it, and the
    search must go on with the clock running (it once looped for ever without stepping)."""
    import threading

    sim = Sim(build_model(shapes.snake(3)))
    reads = iter([(0.5, None)])

    def read():
        return next(reads, (0.0, None))

    out = {}
    params = docking.DockParams(timeout_s=1.0)
    worker = threading.Thread(target=lambda: out.update(r=docking.dock(
        sim, [(3, "yaw"), (2, "yaw")], read, lambda: False, params)), daemon=True)
    worker.start()
    worker.join(120)
    assert not worker.is_alive(), "the controller hangs without advancing the clock"
    assert not out["r"].ok and "not reached" in out["r"].reason
    assert 1.0 <= out["r"].time_s <= 1.0 + 2.0  # the time-out, and the probes under way


def test_the_standing_rectangle_is_the_one_the_servos_can_lift():
    """Chosen by the lifts' static torques against the servos', not by the chain's length:
    with 0.22 N*m only six modules' 2L x L fits (0.18 N*m, its corner lifting an upright
    and a top module); eight need about 0.3, a hexagon's half 0.4 (measured)."""
    w = mod.MASS * -mod.GRAVITY[2] * mod.LENGTH
    assert docking.lift_torques(1, 1) == pytest.approx((0.5 * w, 1.5 * w))
    assert docking.lift_torques(1, 2) == pytest.approx((2.0 * w, 2.5 * w))
    assert docking.standing_rectangle(6) == (2, 1, 1, 1)
    assert max(docking.lift_torques(1, 1)) < mod.SERVO_TORQUE
    fits = {n: docking.standing_rectangle(n) for n in range(3, 13)}
    assert [n for n, r in fits.items() if r] == [6]
    assert docking.standing_rectangle(8, torque=2.5 * w + 1e-9) == (3, 1, 1, 2)
    assert docking.standing_rectangle(8, torque=2.5 * w - 1e-9) is None
    assert docking.standing_curl_stages(list(range(1, 9))) is None


def test_the_standing_curl_bends_the_four_corners_of_its_rectangle():
    six = list(range(11, 17))  # tail to head
    (_, ends), (_, floor) = docking.standing_curl_stages(six)
    assert set(ends) == {11, 15} and set(floor) == {12, 14}  # the 2L x L: 12, 15 upright
    eight = list(range(1, 9))
    (_, ends), (_, floor) = docking.standing_curl_stages(eight, torque=0.5)
    # (3, 1, 1, 2): the tail on top, 2 upright, 3-5 on the floor, 6 upright, 7-8 on top
    assert set(ends) == {1, 6} and set(floor) == {2, 5}
    assert all(v == pytest.approx(-math.pi / 2) for v in {**ends, **floor}.values())
