"""Closed-loop walks: heading hold, a goal, and a controller that hears only the reports."""

import gc
import math

import mujoco
import numpy as np
import pytest

from conro_mj.control.gait import run_controller
from conro_mj.control.steering import Steering
from conro_mj.physics.sim import Sim
from conro_mj.robot import shapes
from conro_mj.runs import pipeline, steer
from conro_mj.sense.observe import Observer
from tests.truth import hidden_truth


def _bench_calibration(asm):
    """A robot's gait measured on the bench (friction 0.3): nine 8 s runs, and two spins for
    a robot with sides."""
    sensed = pipeline.sense(asm)
    found = pipeline.discover_links(sensed)
    gait, mapping, _ = pipeline.choose_gait(found, pipeline.identify(found))
    lateral = steer.sides(found, gait, mapping, sensed.down)
    return steer.bench_calibration(asm, gait, mapping, lateral)


@pytest.fixture(scope="module")
def quadruped_calibration():
    return _bench_calibration(shapes.quadruped())


def test_the_quadruped_can_turn_both_ways(quadruped_calibration):
    lo, hi = quadruped_calibration.turn_range_dps
    assert lo < -5.0 and hi > 5.0  # measured: -24.6 and 15.8 deg/s (mujoco 4.1.0)


def test_the_quadruped_turns_in_place_both_ways(quadruped_calibration):
    """A spin (one side's swing reversed, the girdles' stilled) turns it on the spot
    (measured: -26.2 and +30.8 deg/s on circles of 0.045 and 0.015 m, mujoco 4.2.0; with the
    girdles swinging it pivoted on 0.15-0.25 m circles, not in place)."""
    spins = quadruped_calibration.in_place()
    assert spins.get(-1.0, 0.0) < -15.0 and spins.get(1.0, 0.0) > 15.0, spins


def test_a_goal_behind_is_reached_after_a_turn_in_place(quadruped_calibration):
    run = steer.steer(shapes.quadruped(), 40.0, goal=(-1.0, 0.5), seed=3,
                      calibration=quadruped_calibration)
    st = run.steering
    assert st.spins and st.spins[0][1] is not None, st.spins  # it spun, then walked
    assert st.reached and st.goal_error_m < 0.15, st.goal_error_m


def test_a_heading_is_held_where_the_open_loop_gait_does_not_go(quadruped_calibration):
    run = steer.steer(shapes.quadruped(), 30.0, heading_deg=30.0, seed=1,
                      calibration=quadruped_calibration)
    off = steer.wrap_deg(run.steering.final_heading_deg - 30.0)
    assert abs(off) < 5.0, off
    assert run.walk.distance_m > 2.0 and not run.walk.tipped  # (along the 30 deg heading)
    loose = pipeline.walk(shapes.quadruped(), 30.0, seed=1).walk  # no steering
    d, h = loose.com_path[-1, :2] - loose.com_path[0, :2], loose.heading[:2]
    went = math.degrees(math.atan2(h[0] * d[1] - h[1] * d[0], h @ d))
    assert abs(steer.wrap_deg(went - 30.0)) > 10.0  # the gait alone goes elsewhere


def test_a_heading_is_held_with_no_bench_run_at_all(monkeypatch):
    """bench=False: no bench copy is ever run (the simulator's truth enters nowhere); the
    quadruped's own heading estimate ends within 5 deg of the 30 asked for, on the side
    prior's sign (measured: 30.6 deg, 2.68 m; mujoco 4.2.0)."""
    monkeypatch.setattr(steer, "bench_calibration",
                        lambda *a, **k: pytest.fail("a bench calibration ran"))
    run = steer.steer(shapes.quadruped(), 20.0, heading_deg=30.0, bench=False, seed=1)
    st = run.steering
    assert abs(float(st.trace[-1, 1]) - 30.0) < 5.0
    assert run.to_json()["estimated_travel_deg"] == round(float(st.trace[-1, 1]), 2)
    said = f"its own estimate of its travel: {st.trace[-1, 1]:.1f} deg"
    assert any(said in line for line in st.summary_lines())
    assert run.walk.distance_m > 1.5 and not run.walk.tipped
    out = run.to_json()
    assert out["bench"] is False and out["sideless"] is False
    assert "no bench: the side swing's assumed effect" in st.summary_lines()[0]
    ring = steer.steer(shapes.loop(6), 2.0, heading_deg=10.0, bench=False).steering
    assert ring.sideless and ring.to_json()["sideless"] is True  # it says it cannot steer
    assert any("the side swing steers nothing" in line for line in ring.summary_lines())


def test_a_goal_is_reached_and_reported(quadruped_calibration):
    run = steer.steer(shapes.quadruped(), 60.0, goal=(1.5, 0.4), seed=2,
                      calibration=quadruped_calibration)
    st = run.steering
    assert st.reached and st.goal_error_m < 0.15, st.goal_error_m
    assert run.walk.seconds < 30.0  # it stopped there
    out = run.to_json()
    assert out["goal_error_m"] == round(st.goal_error_m, 4) and out["reached"] is True
    assert out["path_length_m"] >= math.hypot(1.5, 0.4) - 0.15


def test_a_goal_out_of_reach_reports_how_far_it_got(quadruped_calibration):
    run = steer.steer(shapes.quadruped(), 3.0, goal=(5.0, 0.0), seed=2,
                      calibration=quadruped_calibration)
    assert not run.steering.reached and run.walk.seconds == pytest.approx(3.0)
    assert 4.0 < run.steering.goal_error_m < 5.0


class Taped:
    """Steering with every observation and action kept (a tap on the wire)."""

    def __init__(self, inner):
        self.inner, self.tape = inner, []

    def start(self, obs):
        self.tape.append(("start", obs))
        self.inner.start(obs)

    def act(self, obs):
        out = self.inner.act(obs).copy()
        self.tape.append((obs, out))
        return out

    @property
    def done(self):
        return self.inner.done


def _reachable(root, limit=20000):
    seen, todo, out = set(), [root], []
    while todo and len(seen) < limit:
        x = todo.pop()
        if id(x) in seen or isinstance(x, type):
            continue
        seen.add(id(x))
        out.append(x)
        todo.extend(gc.get_referents(x))
    return out


def test_the_steering_hears_only_the_reports(quadruped_calibration):
    """Its actions are a function of the observations alone (replayed away from any
    simulation they repeat exactly), it holds nothing of the simulation, and it runs with
    the plan, layout, power and latches hidden."""
    sensed = pipeline.sense(shapes.quadruped(), seed=4)
    found = pipeline.discover_links(sensed)
    gait, mapping, _ = pipeline.choose_gait(found, pipeline.identify(found))
    lateral = steer.sides(found, gait, mapping, sensed.down)
    make = lambda: Steering(gait, mapping, quadruped_calibration, heading_deg=-40.0,  # noqa: E731
                            sides=lateral)
    taped = Taped(make())
    ref = next(m for m, r in mapping.items() if r == gait.heading_role)
    with hidden_truth():
        run_controller(sensed.sim, taped, Observer(sensed.sim, list(mapping), seed=4),
                       mapping, 6.0, (ref, gait.heading_deg, False))
    held = _reachable(taped.inner)
    assert not any(isinstance(x, (Sim, mujoco.MjData, mujoco.MjModel)) for x in held)
    replay = make()
    for obs, action in taped.tape:
        if obs == "start":
            replay.start(action)
        else:
            assert np.array_equal(replay.act(obs), action)
    assert len(taped.tape) == 301 and abs(replay.u) > 0  # (it was steering, not idle)


@pytest.mark.parametrize("kwargs,says", [
    ({"goal": ("a", 0)}, "a goal is two finite numbers"),
    ({"goal": 5}, "a goal is two finite numbers"),
    ({"heading_deg": "abc"}, "a heading is degrees"),
    ({"heading_deg": 1e300}, "a heading is degrees"),
    ({"heading_deg": 30.0, "goal": (1.0, 0.0)}, "not both"),
    ({"goal": (0.0, 0.0)}, "nothing to walk to"),
    ({"goal": (1.7e308, 1.7e308)}, "more than 1000 m away"),
    ({"goal": (1.0, 0.0), "bench": False}, "a goal needs a bench calibration"),
    ({"bench": "no"}, "bench is True or False"),
])
def test_a_bad_command_is_an_input_error(kwargs, says):
    from conro_mj.errors import InputError

    with pytest.raises(InputError, match=says):
        steer.Command(**kwargs)


@pytest.fixture(scope="module")
def hexapod_calibration():
    return _bench_calibration(shapes.hexapod())


def test_the_hexapod_turns_in_place_both_ways(hexapod_calibration):
    """A spin (one side's swing reversed, the centre line's stilled) turns it on the spot
    (measured: -28.1 and +25.3 deg/s on circles of 0.048 and 0.051 m, mujoco 4.2.0); its
    walking turns reach only -6.7 and 9.5 deg/s."""
    spins = hexapod_calibration.in_place()
    assert spins[-1.0] < -15.0 and spins[1.0] > 15.0, spins
    lo, hi = hexapod_calibration.turn_range_dps
    assert max(-lo, hi) < 15.0  # a spin turns faster than any walking command


def test_a_heading_behind_is_turned_to_in_place_then_walked(hexapod_calibration):
    run = steer.steer(shapes.hexapod(), 12.0, heading_deg=150.0, seed=1,
                      calibration=hexapod_calibration)
    st = run.steering
    assert len(st.spins) == 1 and st.spins[0][2] == 1.0, st.spins  # left, the shorter way
    start, end, _ = st.spins[0]
    assert end is not None and end - start < 8.0  # the walking turn (9.5 deg/s) takes 16 s
    at = st.trace[np.searchsorted(st.trace[:, 0], end), 1]
    assert abs(steer.wrap_deg(at - 150.0)) < 15.0, at  # (the controller's own estimate)
    w = run.walk
    k = np.searchsorted(w.times, end)
    assert np.linalg.norm(w.com_path[k, :2] - w.com_path[0, :2]) < 0.15  # in place
    assert np.linalg.norm(w.com_path[-1, :2] - w.com_path[k, :2]) > 0.15  # then it walked
    assert run.to_json()["turns_in_place"][0]["spin"] == 1.0
