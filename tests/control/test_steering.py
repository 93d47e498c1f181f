"""The steering controller's decisions on a calibration written by hand (no simulation)."""

import dataclasses

import numpy as np
import pytest

from conro_mj.control.gait import Gait, JointWave
from conro_mj.control.steering import Calibration, Steering, side_prior, wrap_deg
from conro_mj.sense.observe import Observation


def _steering(rates, speed=0.1, limits=(-1.0, 1.0)):
    cal = Calibration((-1.0, -0.5, 0.0, 0.5, 1.0), rates, (speed,) * 5, (0.0,) * 5,
                      limits=limits)
    gait = Gait(1.0, {"a": {"yaw": JointWave(0.1)}}, "a")
    return Steering(gait, {1: "a"}, cal, goal=(1.0, 0.0)), cal


def test_the_command_asked_for_a_rate_is_the_nearest_in_the_table():
    _, cal = _steering((-20.0, -10.0, 0.0, 10.0, 20.0))
    assert cal.command_for(10.0) == pytest.approx(0.5)
    assert cal.command_for(-15.0) == pytest.approx(-0.75)
    assert cal.command_for(99.0) == pytest.approx(1.0)  # saturates
    _, one_way = _steering((5.0, 8.0, 10.0, 20.0, 30.0))  # turns left whatever it is told
    assert one_way.command_for(-5.0) == pytest.approx(-1.0)  # the slowest left turn


def test_the_side_prior_turns_clockwise_on_the_side_swing_alone_and_knows_no_speed():
    """Heading hold without a bench: a left turn asks for a negative command (the right
    side's swing wider), on the side modulation only; no goal can be dead-reckoned on it
    (speed 0) and no turn in place is known."""
    cal = side_prior(20.0)
    assert cal.mix == (0.0, 1.0) and cal.turn_range_dps == pytest.approx((-20.0, 20.0))
    assert cal.command_for(10.0) == pytest.approx(-0.5)
    assert cal.command_for(-40.0) == pytest.approx(1.0)
    assert cal.speed(0.3) == 0.0 and cal.in_place() == {}
    assert side_prior(10.0).command_for(10.0) == pytest.approx(-1.0)  # a lower rate: more u
    for bad in (0.0, -5.0, float("nan")):
        with pytest.raises(ValueError, match="positive number of deg/s"):
            side_prior(bad)


def test_commands_beyond_the_limits_are_never_chosen():
    _, cal = _steering((-20.0, -10.0, 0.0, 10.0, 20.0), limits=(-0.5, 1.0))
    assert cal.command_for(-20.0) == pytest.approx(-0.5)
    assert cal.turn_range_dps == pytest.approx((-10.0, 20.0))


def test_a_goal_is_turned_to_the_quicker_way_and_straight_on_from_inside_the_circle():
    s, _ = _steering((-5.0, -2.5, 0.0, 20.0, 40.0))  # left at 40 deg/s, right at 5
    # a goal 100 deg to the right: right takes 20 s, left (260 deg) 6.5 s
    to = 3.0 * np.array([np.cos(np.radians(-100)), np.sin(np.radians(-100))])
    assert s._way_round(to, -100.0, 0.0) == pytest.approx(260.0)
    # 30 deg to the right: 6 s right, 8.25 s left
    to = 3.0 * np.array([np.cos(np.radians(-30)), np.sin(np.radians(-30))])
    assert s._way_round(to, -30.0, 0.0) == pytest.approx(-30.0)
    # 0.1 m to the right, inside the right turn's circle (radius 1.15 m): the tight loop left
    assert s._way_round(np.array([0.0, -0.1]), -90.0, 0.0) == pytest.approx(270.0)
    # a robot that only turns left, a goal inside its left circle (radius 0.19 m): straight on
    left_only, _ = _steering((5.0, 8.0, 10.0, 20.0, 30.0))
    assert left_only._way_round(np.array([0.0, 0.1]), 90.0, 0.0) == 0.0
    assert left_only._way_round(np.array([0.0, 1.0]), 90.0, 0.0) == pytest.approx(90.0)
    assert wrap_deg(270.0) == -90.0


def test_a_walker_heads_for_a_goal_on_the_arc_through_it_where_that_arc_is_gentle():
    """Pure pursuit: the arc leaving along the travel direction through the goal turns at
    2 v sin(err) / distance; a sharper arc than half the fastest turn that way, a goal more
    than 90 deg off, and a ring are left to the heading law."""
    s, cal = _steering((-20.0, -10.0, 0.0, 10.0, 20.0), speed=0.1)
    s._recent.append(0.0)
    rate = np.degrees(2 * 0.1 * np.sin(np.radians(30.0)) / 1.0)  # 5.73 deg/s
    assert s._pursuit(30.0, 1.0) == pytest.approx(rate)
    assert s._pursuit(-30.0, 1.0) == pytest.approx(-rate)
    assert s._pursuit(30.0, 0.5) is None  # 11.5 deg/s: more than half of 20
    assert s._pursuit(30.0, 8.0) == pytest.approx(rate / 2)  # steered for as if 2 m off
    one_way, _ = _steering((5.0, 8.0, 10.0, 20.0, 30.0))  # turns left only
    one_way._recent.append(0.0)
    assert one_way._pursuit(30.0, 1.0) == pytest.approx(rate)
    assert one_way._pursuit(-30.0, 1.0) is None  # no right turn at all
    # in the controller: the pursuit's command, not the heading law's (err / 2 s = 15 deg/s)
    s.position = np.array([1.0, 0.0]) - np.array([np.cos(np.radians(30.0)),
                                                    np.sin(np.radians(30.0))])
    s.dt = 0.02
    assert s._command(1.0, 0.0) == pytest.approx(cal.command_for(rate))
    assert cal.command_for(rate) != pytest.approx(cal.command_for(15.0))
    ring = Steering(dataclasses.replace(s.gait, rolls=True), s.mapping, cal, goal=(1.0, 0.0))
    ring.position, ring.dt = s.position.copy(), 0.02
    assert ring._command(1.0, 0.0) == pytest.approx(cal.command_for(15.0))


def _spinning(spin_rates, spin_speeds=(0.02, 0.02), tipped=(False, False), goal=None,
              heading_deg=0.0):
    cal = Calibration((-1.0, -0.5, 0.0, 0.5, 1.0), (-10.0, -5.0, 0.0, 5.0, 10.0), (0.1,) * 5,
                      (0.0,) * 5, spin_rates_dps=spin_rates, spin_speeds_mps=spin_speeds,
                      spin_tipped=tipped)
    gait = Gait(1.0, {"l": {"yaw": JointWave(0.2)}, "r": {"yaw": JointWave(0.2)},
                      "c": {"yaw": JointWave(0.2, 0.05)}}, "l")
    steering = Steering(gait, {1: "l", 2: "r", 3: "c"}, cal, heading_deg=heading_deg,
                        goal=goal, sides={1: 0.1, 2: -0.1, 3: 0.0})
    return steering, cal


def _observation(t: float) -> Observation:
    level = np.repeat(np.eye(3)[None], 3, axis=0)
    return Observation(t, t, 0.02, (1, 2, 3), np.zeros((3, 2)), np.zeros((3, 2)),
                       np.zeros((3, 3)), np.tile([0.0, 0.0, -9.81], (3, 1)), level, level)


def test_a_spin_turns_in_place_only_fast_enough_on_a_small_enough_circle_upright():
    _, cal = _spinning((-20.0, 25.0), (0.02, 0.03))
    assert cal.in_place() == {-1.0: -20.0, 1.0: 25.0}
    assert cal.spin_radius_m(1.0) == pytest.approx(0.03 / np.radians(25.0))
    assert cal.spin_towards(-90.0) == -1.0 and cal.spin_towards(40.0) == 1.0
    _, slow = _spinning((-3.0, 25.0))  # below IN_PLACE_RATE_DPS
    assert slow.in_place() == {1.0: 25.0} and slow.spin_towards(-90.0) is None
    _, wide = _spinning((-20.0, 25.0), (0.02, 0.2))  # a 0.46 m circle: a pivot, not in place
    assert wide.in_place() == {-1.0: -20.0}
    _, fell = _spinning((-20.0, 25.0), tipped=(True, False))
    assert fell.in_place() == {1.0: 25.0}
    _, same_way = _spinning((15.0, 25.0))  # both spins turn left: the faster is taken
    assert same_way.spin_towards(90.0) == 1.0 and same_way.spin_towards(-90.0) is None
    _, none = _spinning((0.0, 0.0), (0.0, 0.0))  # not measured (no sides)
    assert none.in_place() == {}


def test_far_off_headings_are_turned_to_in_place_until_near_then_walked():
    s, _ = _spinning((-20.0, 25.0))
    assert s._spin_to(90.0) and s.spinning == 1.0  # beyond SPIN_ABOVE_DEG: spin left
    assert s._spin_to(30.0)  # still spinning until SPIN_UNTIL_DEG
    assert not s._spin_to(5.0) and s.spinning is None  # near: walk on
    assert not s._spin_to(30.0)  # within SPIN_ABOVE_DEG: the walking turn
    assert s._spin_to(-120.0) and s.spinning == -1.0
    assert not s._spin_to(20.0) and s.spinning is None  # overshot: stop
    assert [sp for _, _, sp in s.spins] == [1.0, -1.0] and s.spins[-1][1] is not None
    ring = Steering(dataclasses.replace(s.gait, rolls=True), s.mapping, s.cal)
    assert not ring._spin_to(120.0)  # a ring never spins
    one_way, _ = _spinning((-20.0, 2.0))  # no left spin: a left turn is walked
    assert not one_way._spin_to(120.0) and one_way.spinning is None


def test_a_spin_starts_and_ends_on_the_way_it_will_walk_once_it_ends():
    """A gait whose travel angle changes with the command: the error of its present travel
    and of the way it walks at command 0 once a spin ends differ. A spin starts only where
    both lie far off the same way and ends on the second, so it does not restart at once."""
    s, _ = _spinning((-20.0, 25.0))
    assert not s._spin_to(90.0, 5.0) and s.spinning is None  # it would walk there anyway
    assert not s._spin_to(90.0, -100.0)  # the two disagree on the way round
    assert s._spin_to(90.0, 100.0) and s.spinning == 1.0
    assert s._spin_to(5.0, 30.0)  # its present travel is near, its walk not yet
    assert not s._spin_to(80.0, 5.0) and s.spinning is None  # the walk is near: it ends
    assert not s._spin_to(80.0, 5.0) and len(s.spins) == 1  # and does not start again


def test_a_goal_just_off_the_heading_never_starts_a_spin_it_would_stop_at_once():
    """A goal 5 deg to the right inside the right turn's circle: the walking controller turns
    the long way (355 deg left), a turn in place would be the short one: no spin (a spin
    chosen on the long way and stopped on the short one restarted every period)."""
    s, _ = _spinning((-20.0, 25.0), goal=(0.05, -0.004))
    s.start(_observation(0.0))
    for k in range(1, 20):
        s.act(_observation(0.02 * k))
    assert s.spins == []


def test_a_goal_passed_ends_the_walk_without_starting_a_turn_in_place():
    """Passed within PASS_RADIUS_M, the goal now behind: done, and no spin begins in the
    period that ends the run (it was recorded as a turn in place that never ended)."""
    s, _ = _spinning((-20.0, 25.0), goal=(1.0, 0.0))
    s.start(_observation(0.0))
    s.position = np.array([1.05, 0.0])  # 5 cm past it, walking along +x
    s._t = 5.0
    s._command(1.0, 0.0)
    assert s.done and s.spins == [] and s.spinning is None


def test_a_spin_reverses_the_swing_of_one_side_and_stills_the_centre_line():
    s, _ = _spinning((-20.0, 25.0), heading_deg=150.0)
    s.start(_observation(0.0))
    spun = s.act(_observation(1.25))  # a quarter cycle in: the swing at its peak
    assert s.spinning == 1.0  # 150 deg to the left: spin left (the left side reversed)
    np.testing.assert_allclose(spun[:, 0], [-0.2, 0.2, 0.05])  # the centre: its offset only
    fixed = Steering(s.gait, s.mapping, None, turn=0.0, sides=s.sides, spin=-1.0)
    fixed.start(_observation(0.0))
    np.testing.assert_allclose(fixed.act(_observation(1.25))[:, 0], [0.2, -0.2, 0.05])
    walking = Steering(s.gait, s.mapping, None, turn=0.0, sides=s.sides)
    walking.start(_observation(0.0))
    np.testing.assert_allclose(walking.act(_observation(1.25))[:, 0], [0.2, 0.2, 0.25])
    with pytest.raises(ValueError, match="a spin is one of"):
        Steering(s.gait, s.mapping, None, turn=0.0, spin=0.5)


def _bench(tips_beyond: float, side: float):
    """A fake bench run for steering.calibrate: the robot turns 10 deg/s per unit of
    command and tips over at commands of at least `tips_beyond` on the `side` (+1, -1)."""
    def run(s: Steering):
        t = np.linspace(0.0, 8.0, 401)
        heading = 10.0 * s.fixed * t
        a = np.radians(heading)
        path = np.cumsum(0.002 * np.stack([np.cos(a), np.sin(a)], 1), axis=0)
        trace = [(ti, hi) for ti, hi in zip(t, heading, strict=True)]
        return t, path, trace, s.fixed * side >= tips_beyond - 1e-12
    return run


@pytest.mark.parametrize("tips_beyond,side,want", [
    (0.5, 1.0, (-1.0, 0.25)),  # the gentlest left turn tips it: halved once
    (0.25, -1.0, (-0.125, 1.0)),  # halved twice on the right
    (0.1, 1.0, (-1.0, 0.0)),  # still tipping at REFINE_MIN: no left turn at all
    (2.0, 1.0, (-1.0, 1.0)),  # never tips: the plain commands only
])
def test_a_calibration_tries_gentler_commands_where_the_gentlest_tipped_the_robot(
        tips_beyond, side, want):
    from conro_mj.control.steering import COMMANDS, REFINE_MIN, calibrate

    gait = Gait(1.0, {"a": {"yaw": JointWave(0.1)}}, "a")
    cal = calibrate(_bench(tips_beyond, side), gait, {1: "a"}, spins=False)
    assert cal.limits == pytest.approx(want)
    extra = sorted(set(cal.commands) - set(COMMANDS), key=abs)
    assert all(abs(u) >= REFINE_MIN - 1e-12 for u in extra)
    assert (extra == []) == (tips_beyond > 1.0)
    assert cal.command_for(20.0) <= want[1] + 1e-9  # nothing beyond the limits is sent
    assert cal.rate(0.25) == pytest.approx(2.5, abs=0.1)


def _arc_bench(turn_dps: float, odometry: float = 1.0):
    """A fake bench run: the robot walks 0.1 m/s exactly along its heading, which turns
    `turn_dps` per unit of command; its trace's x, y (a ring's wheel odometry) count
    `odometry` times the path."""
    def run(s: Steering):
        t = np.linspace(0.0, 8.0, 401)
        heading = turn_dps * s.fixed * t
        a = np.radians(heading)
        path = np.cumsum(0.002 * np.stack([np.cos(a), np.sin(a)], 1), axis=0)
        trace = [(ti, hi, odometry * x, odometry * y)
                 for ti, hi, (x, y) in zip(t, heading, path, strict=True)]
        return t, path, trace, False
    return run


def test_a_walk_along_its_heading_has_no_travel_offset_however_fast_it_turns():
    """The travel angle is the chord's against the heading halfway along it: measured at the
    chord's end it would read half a cycle's turn (here -10 deg at full command)."""
    from conro_mj.control.steering import calibrate

    gait = Gait(1.0, {"a": {"yaw": JointWave(0.1)}}, "a")
    cal = calibrate(_arc_bench(20.0), gait, {1: "a"}, spins=False)
    assert cal.rate(1.0) == pytest.approx(20.0, abs=0.1)
    assert cal.travel_deg == pytest.approx((0.0,) * 5, abs=0.5)  # the path leads by 0.2
    assert cal.roll_scale == 1.0  # not a ring


def test_a_ring_calibrates_its_wheel_odometry_against_the_path_it_rolled():
    from conro_mj.control.steering import calibrate

    ring = Gait(1.0, {"a": {"pitch": JointWave(0.1)}}, "a", rolls=True)
    for counted in (0.8, 1.25):
        cal = calibrate(_arc_bench(5.0, odometry=counted), ring, {1: "a"}, spins=False)
        assert cal.roll_scale == pytest.approx(1.0 / counted, rel=1e-3)


def test_a_turn_command_swings_at_most_at_the_slew_rate_a_rings_slower():
    from conro_mj.control.steering import COMMAND_SLEW_S

    cal = Calibration((-1.0, -0.5, 0.0, 0.5, 1.0), (-10.0, -5.0, 0.0, 5.0, 10.0), (0.1,) * 5,
                      (0.0,) * 5)
    for rolls in (True, False):
        gait = Gait(1.0, {"a": {"pitch": JointWave(0.1)}}, "a", rolls=rolls)
        s = Steering(gait, {1: "a", 2: "a", 3: "a"}, cal, heading_deg=90.0)  # far left
        s.start(_observation(0.0))
        commands = []
        for k in range(1, 200):
            s.act(_observation(0.02 * k))
            commands.append(s.u)
        steps = np.abs(np.diff([0.0, *commands]))
        rate = 0.02 / COMMAND_SLEW_S[rolls]  # per 20 ms report
        assert steps.max() == pytest.approx(rate) and max(commands) == pytest.approx(1.0)
        assert np.argmax(np.array(commands) > 1.0 - 1e-9) == pytest.approx(1.0 / rate - 1,
                                                                          abs=1)
    assert COMMAND_SLEW_S[True] > COMMAND_SLEW_S[False] > 0


def test_a_calibration_measures_where_a_gait_that_turns_at_zero_walks_straight():
    """Heading rate 10 (u + 0.7) deg/s, travel angle 30 |u + 0.7| deg: straight at u = -0.7,
    where it walks along its heading, which a line between -1 and -0.5 would put at 7.8."""
    from conro_mj.control.steering import COMMANDS, calibrate

    def run(s: Steering):
        t = np.linspace(0.0, 8.0, 401)
        heading = 10.0 * (s.fixed + 0.7) * t
        a = np.radians(heading + 30.0 * abs(s.fixed + 0.7))
        path = np.cumsum(0.002 * np.stack([np.cos(a), np.sin(a)], 1), axis=0)
        return t, path, [(ti, hi) for ti, hi in zip(t, heading, strict=True)], False

    gait = Gait(1.0, {"a": {"yaw": JointWave(0.1)}}, "a")
    cal = calibrate(run, gait, {1: "a"}, spins=False)
    assert sorted(set(cal.commands) - set(COMMANDS)) == [pytest.approx(-0.7)]
    assert cal.command_for(0.0) == pytest.approx(-0.7)
    assert cal.travel(-0.7) == pytest.approx(0.0, abs=0.5)
