"""Runs in which the shape changes: detection, re-identification, the gait switch, on one clock."""

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conro_mj.robot import module as mod
from conro_mj.runs import reconfigure, scenario
from tests.truth import hidden_truth

ROOT = Path(__file__).resolve().parents[2]


def _scenario(robot, seconds, events, **kw):
    return scenario.from_dict({"robot": robot, "seconds": seconds, "events": events} | kw)


@pytest.fixture(scope="module")
def dropped():
    """The quadruped drops its front right leg at 4 s; targets recorded every control step."""
    sc = _scenario("quadruped", 9.0, [{"at": 4.0, "undock": {"module": 9}}])
    seen = []

    def hook(run, t):
        seen.append((t, _targets(run)))

    return reconfigure.run_scenario(sc, on_control=hook), seen


def _targets(run):
    sim = run.sim
    return {(m, j): float(sim.targets()[h.actuator[j]]) for m, h in sim.robot.modules.items()
            for j in mod.JOINTS}


def test_a_dropped_leg_is_detected_rediscovered_and_walked_without(dropped):
    out, _ = dropped
    (e,) = out.events
    assert e.ok and e.kind == "undock" and e.module == 9
    # detected within two probe periods; the re-discovery after it
    assert 4.0 < e.detected_s <= 4.0 + 2 * mod.WATCH_PERIOD
    assert e.detected_s < e.rediscovered_s < e.detected_s + 1.0
    assert e.identified is None and e.gait_source == "synthesized"  # no 5-module entry
    first, second = out.segments
    assert first.identified == "quadruped" and first.gait_source == "catalog"
    assert 9 in first.modules and 9 not in second.modules
    assert second.from_s == pytest.approx(e.rediscovered_s, abs=0.021)
    assert out.gone == [9] and out.missing == []
    assert first.distance_m > first.robot_length_m  # the catalog gait walked until the event
    assert not out.tipped


def test_the_gait_switch_is_ramped(dropped):
    out, seen = dropped
    switch = out.segments[1].from_s
    ramp = switch + reconfigure.SWITCH_RAMP_S

    def steps(lo, hi):
        return [max(abs(b[k] - a[k]) for k in a if k[0] != 9)
                for (ta, a), (tb, b) in zip(seen, seen[1:], strict=False) if lo <= ta <= hi]

    # the new gait's targets reached over SWITCH_RAMP_S, not in one step: no control step
    # of the ramp changes a target by more than the new gait itself does once it runs
    # (about 0.12 rad per 20 ms, up to 0.17 where the steering swings one side's limbs wider)
    # and the ramp's own share, 1/50 of the difference per step (a jump would be all of it)
    assert max(steps(switch - 0.1, ramp)) <= max(steps(ramp, ramp + 2.0)) + 0.02
    assert max(steps(switch - 0.1, switch + 0.2)) < 0.1
    # and the switch did change the targets (the test would be empty otherwise)
    before = seen[[t for t, _ in seen].index(min(t for t, _ in seen if t >= switch))][1]
    later = [b for t, b in seen if t >= switch + reconfigure.SWITCH_RAMP_S][0]
    assert max(abs(later[k] - before[k]) for k in before if k[0] != 9) > 0.1


def test_a_dead_module_is_missing_and_the_rest_goes_on():
    sc = _scenario("hexapod", 7.0, [{"at": 3.0, "kill": {"module": 7}}])
    out = reconfigure.run_scenario(sc)
    (e,) = out.events
    assert e.ok and 3.0 < e.detected_s <= 3.0 + 2 * mod.WATCH_PERIOD + 0.1
    assert out.missing == [7] and out.gone == []
    assert len(out.segments) == 2 and 7 not in out.segments[1].modules
    assert out.segments[1].gait_source == "synthesized"


def test_modules_cut_off_behind_a_dead_one_are_missing_not_gone():
    """The hexapod's middle spine module dies: its legs and the front of the spine are cut
    off (alive, unreachable); the leg that left before by its own latch is gone."""
    sc = _scenario("hexapod", 8.0, [{"at": 2.5, "undock": {"module": 9}},
                                    {"at": 4.5, "kill": {"module": 2}}])
    out = reconfigure.run_scenario(sc)
    assert all(e.ok for e in out.events)
    assert out.gone == [9]
    assert out.missing == [2, 3, 6, 7, 8]
    assert sorted(out.segments[-1].modules) == [1, 4, 5]


@pytest.mark.parametrize("robot", ["hexapod", "loop8"])
def test_no_switch_without_a_change(robot):
    """Links that come and go during a catalog gait (legs passing faces) switch nothing."""
    out = reconfigure.run_scenario(_scenario(robot, 10.0, []))
    assert [r.reason for r in out.rediscoveries] == ["start"]
    assert len(out.segments) == 1 and out.segments[0].identified == robot


def test_loss_delays_but_detects():
    sc = _scenario("quadruped", 7.0, [{"at": 3.0, "undock": {"module": 9}}], loss=0.3, seed=2)
    out = reconfigure.run_scenario(sc)
    (e,) = out.events
    assert e.ok and e.detected_s is not None and e.rediscovered_s is not None
    assert out.gone == [9] and 9 not in out.segments[-1].modules


@pytest.mark.parametrize("robot, event", [("quadruped", {"undock": {"module": 9}}),
                                           ("quadruped", {"kill": {"module": 7}}),
                                           ("hexapod", {"undock": {"module": 7}})])
def test_a_change_during_the_first_discovery_leaves_a_robot_that_walks(robot, event):
    """Mid-search, a latch opens or a module dies: the lists then disagree (one end still
    lists the other). The host walks the modules that links both ends report join."""
    out = reconfigure.run_scenario(_scenario(robot, 3.0, [{"at": 1.0} | event]))
    (seg,) = out.segments
    (module,) = event[next(iter(event))].values()
    assert module not in seg.modules and seg.gait_source == "synthesized"
    assert out.rediscoveries[0].reason == "start"


def test_a_reason_is_given_exactly_when_an_event_was_not_detected():
    late = reconfigure.run_scenario(
        _scenario("quadruped", 4.0, [{"at": 3.9, "kill": {"module": 7}}]))
    (e,) = late.events
    assert e.detected_s is None and "run ended before a report" in e.reason
    # during a lossy first discovery: the lists were gathered before, a report comes after
    early = reconfigure.run_scenario(
        _scenario("snake6", 6.0, [{"at": 2.0, "undock": {"module": 3}}], loss=0.3))
    (e,) = early.events
    assert e.detected_s is not None and e.reason is None


def test_same_seed_same_run():
    sc = _scenario("quadruped", 6.0, [{"at": 3.0, "undock": {"module": 9}}], seed=4)
    a, b = (reconfigure.run_scenario(sc).to_json() for _ in range(2))
    assert a == b
    c = reconfigure.run_scenario(dataclasses.replace(sc, seed=5)).to_json()
    assert c["segments"][0]["distance_m"] != a["segments"][0]["distance_m"]


def test_an_event_that_cannot_happen_at_run_time_fails_with_a_reason():
    sc = _scenario("quadruped", 5.0, [{"at": 2.0, "undock": {"module": 9}}])
    sc = dataclasses.replace(sc, events=sc.events + (scenario.Event(3.0, "undock", 9),))
    out = reconfigure.run_scenario(sc)
    assert out.events[0].ok and not out.events[1].ok
    assert "already open" in out.events[1].reason


def test_the_command_prints_one_json_object():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "reconfigure.py"),
                        "quadruped-drops-leg", "--json", "--no-record"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out) >= {"events", "segments", "tipped", "recording"}
    (e,) = out["events"]
    assert set(e) == {"at", "kind", "module", "ok", "done_s", "detected_s", "rediscovered_s",
                      "identified", "gait_source", "reason"}
    assert e["ok"] and out["recording"] is None
    assert all(set(s) >= {"from_s", "to_s", "identified", "distance_m"}
               for s in out["segments"])
    assert np.isclose(out["segments"][-1]["to_s"], 30.0)


@pytest.mark.parametrize("leg", [9, 3])
def test_the_robot_walks_away_from_the_leg_it_dropped(leg):
    """The host knows where the leg was on its last discovered structure: it steers its new
    gait away from there, backing away (the gait played backwards) where that is nearer
    the way. Turning round beside it instead pushed leg 9 0.064-0.077 m and leg 3 0.125 m;
    open loop leg 9 went 0.48-0.68 m in 8 of 10 seeds (scripts/bench_reconfigure.py)."""
    sc = _scenario("quadruped", 28.5, [{"at": 8.0, "undock": {"module": leg}}])
    track = {}

    def hook(run, t):
        r = run.running
        if r is not None and leg not in r.mapping and "start" not in track:
            track["start"] = (run.sim.com([leg]).copy(), run.sim.com(list(r.mapping)))
        if "start" in track:
            track["end"] = (run.sim.com([leg]).copy(), run.sim.com(list(r.mapping)))
            track["pushed"] = max(track.get("pushed", 0.0), float(np.linalg.norm(
                (track["end"][0] - track["start"][0])[:2])))

    out = reconfigure.run_scenario(sc, on_control=hook)
    (p0, c0), (p1, c1) = track["start"], track["end"]
    assert out.segments[1].to_s - out.segments[1].from_s >= 20.0
    apart = np.linalg.norm((p1 - c1)[:2]) - np.linalg.norm((p0 - c0)[:2])
    assert apart >= 0.3 and track["pushed"] < 0.02
    assert out.segments[1].reversed and out.segments[1].to_json()["reversed"]
    lines = reconfigure.summary_lines(out)
    assert sum("backing away" in line for line in lines) == 1  # the second segment's line
    assert not out.segments[0].reversed and not out.tipped


def test_the_film_of_a_scenario_has_every_frame_and_is_named_in_the_json(tmp_path, capsys):
    from conro_mj import cli
    from conro_mj.runs.record_video import frames_in

    plan = tmp_path / "drop.json"
    plan.write_text(json.dumps({"robot": "quadruped", "seconds": 2.5, "seed": 0,
                                "events": [{"at": 2.0, "undock": {"module": 9}}]}))
    film = tmp_path / "drop.mp4"
    assert cli.main(["reconfigure", str(plan), "--no-record", "--video", str(film),
                     "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["video"] == str(film) and out["events"][0]["detected_s"] is not None
    assert frames_in(film) == 75  # 2.5 s at 30 frames per second
    assert cli.main(["reconfigure", str(plan), "--no-record", "--video",
                     str(tmp_path / "x.gif")]) == 2
    assert "--video" in capsys.readouterr().err and not (tmp_path / "x.gif").exists()


def test_the_snake_closes_its_loop_guided_by_ir_without_the_truth():
    """With the plan, the layout, power and latch state hidden from all but the physics and
    the firmware (tests/truth.py)."""
    base = scenario.load_scenario("snake-closes-loop")
    with hidden_truth():
        out = reconfigure.Run(dataclasses.replace(base, seconds=12.5)).run()
    (e,) = out.events
    assert e.ok, e.reason
    assert e.at < e.done_s < e.detected_s < e.rediscovered_s
    assert e.identified == "loop6" and e.gait_source == "catalog"
    ring = out.segments[-1]
    assert ring.identified == "loop6" and sorted(ring.modules) == [1, 2, 3, 4, 5, 6]
    assert ring.displacement_m > 0.2 and not ring.tipped  # it rolls, standing
    # the snake's gait does not come back on the closed ring while the host catches up
    assert [s.identified for s in out.segments if s.to_s > e.done_s] == ["loop6"]
    assert not out.tipped


def test_a_seven_snake_curls_flat_and_closes_its_loop_aimed_by_what_the_host_knows():
    """A chain length no code names: the flat curl, the aim by the discovered structure and
    the reported angles, the IR search; latched with the truth hidden by the end of the
    aim's contact stage (measured: 3.4 s after the curl began; the IR search alone 5.1 s),
    then re-discovered with the dock made and walked on."""
    from conro_mj.robot import shapes

    sc = _scenario(shapes.snake(7, host=(1, 4)).to_json(), 8.0,
                   [{"at": 1.0, "dock": {"active": 7, "passive": 1, "port": 3}}])
    with hidden_truth():
        out = reconfigure.Run(sc).run()
    (e,) = out.events
    assert e.ok, e.reason
    began = out.segments[0].to_s  # the snake's gait stops: the curl begins
    to_contact_s = 2 * mod.DOCK_AIM_ROUNDS * mod.DOCK_AIM_HOLD_S  # the standoff, contact
    assert e.done_s < began + mod.CURL_SECONDS + 0.5 + to_contact_s + 0.5
    # the re-discovery is credited only when it shows the dock made (reconfigure._shows)
    assert e.done_s < e.rediscovered_s <= out.segments[-1].from_s + 0.021


def test_a_dock_out_of_reach_fails_with_a_reason_and_the_robot_walks_on():
    sc = _scenario("quadruped", 8.0, [{"at": 2.0, "undock": {"module": 9}},
                                      {"at": 3.0, "dock": {"active": 9, "passive": 3,
                                                           "port": 3}}],
                   dock_timeout_s=1.5)
    out = reconfigure.run_scenario(sc)
    undock, dock = out.events
    assert undock.ok and not dock.ok
    assert "no IR signal" in dock.reason or "latch tolerance" in dock.reason
    assert out.segments[-1].to_s == pytest.approx(8.0, abs=0.03)
    assert out.segments[-1].from_s > 3.0 and out.segments[-1].displacement_m > 0.05


def test_events_during_a_guided_dock_happen_on_time_and_the_run_ends_on_time():
    sc = _scenario("snake6", 9.0, [{"at": 2.0, "dock": {"active": 6, "passive": 1,
                                                        "port": 2}},
                                   {"at": 4.0, "kill": {"module": 3}}], dock_timeout_s=30)
    out = reconfigure.run_scenario(sc)
    dock, kill = out.events
    assert not dock.ok and dock.reason
    assert kill.ok and kill.done_s == pytest.approx(4.0, abs=0.021)
    assert kill.detected_s is not None and kill.detected_s < 4.0 + 2 * mod.WATCH_PERIOD + 0.5
    assert all(s.to_s <= 9.0 + 1e-9 for s in out.segments)


def test_undocked_and_docked_again_at_once_walks_on():
    sc = _scenario("quadruped", 8.0, [{"at": 3.0, "undock": {"module": 9}},
                                      {"at": 3.0, "dock": {"active": 9, "passive": 7,
                                                           "port": 4}}])
    out = reconfigure.run_scenario(sc)
    assert all(e.ok for e in out.events)
    last = out.segments[-1]
    assert last.identified == "quadruped" and last.to_s == pytest.approx(8.0, abs=0.021)
    assert last.displacement_m > 0.2 and out.gone == []


DOCK_6 = {"dock": {"active": 6, "passive": 1, "port": 3}}
LOOP_SNAKE = json.loads((scenario.SCENARIO_DIR / "snake-closes-loop.json").read_text())["robot"]


@pytest.mark.parametrize("event, reason", [
    ({"kill": {"module": 6}}, "module 6 of the chain fell silent"),
    ({"kill": {"module": 1}}, "module 1 of the chain fell silent"),
    ({"undock": {"module": 3}}, "module 3 of the chain reported a changed dock"),
])
def test_a_guided_dock_stops_when_its_chain_breaks(event, reason):
    """Power lost at either end, or a latch of the curling chain opened: the approach ends
    when the change report reaches the host (within two watch periods), with that reason,
    not the IR time-out's; it is run with the truth hidden, so nothing else can tell it."""
    sc = _scenario(LOOP_SNAKE, 6.0, [{"at": 2.0, **DOCK_6}, {"at": 3.0, **event}])
    with hidden_truth():
        dock, other = reconfigure.run_scenario(sc).events
    assert other.ok and not dock.ok and reason in dock.reason, dock.reason
    heard = float(re.search(r"at (\d+\.\d+) s", dock.reason).group(1))
    assert other.done_s < heard <= other.done_s + 2 * mod.WATCH_PERIOD
    assert heard == pytest.approx(other.detected_s, abs=0.021)  # when the host heard


@pytest.mark.parametrize("name, seconds", [("quadruped-drops-leg", 10.0),
                                           ("module-dies", 10.0)])
def test_the_shipped_scenarios_run_with_the_truth_hidden(name, seconds):
    """Every event is detected, re-discovered and walked on with the plan, the layout,
    power and latch state hidden from the run's control (snake-closes-loop: above)."""
    base = scenario.load_scenario(name)
    with hidden_truth():
        out = reconfigure.Run(dataclasses.replace(base, seconds=seconds)).run()
    assert all(e.ok and e.detected_s is not None and e.rediscovered_s is not None
               for e in out.events)
    assert len(out.segments) == 1 + len(out.events) and not out.tipped


def test_the_truth_guard_catches_a_reader():
    """The guard itself: control code that reads power state fails inside it."""
    sc = _scenario("snake6", 1.0, [])
    run = reconfigure.Run(sc)
    with hidden_truth(), pytest.raises(AssertionError, match="which modules have power"):
        run.sim.unpowered  # noqa: B018 (a read from a test: not physics, not firmware)
    assert run.sim.unpowered == set()  # outside the block it reads as before


def test_a_dock_aimed_at_a_module_off_the_hosts_robot_is_refused_at_once():
    """The host knows no chain to a module of another robot: no curl, no 17 s of standing
    still waiting for an IR signal."""
    robot = json.loads(json.dumps(LOOP_SNAKE))
    robot["modules"].append({"id": 9})
    robot["spare"] = [{"id": 9, "position": [0.0, 0.5, 0.02]}]
    robot["modules"].pop()
    sc = _scenario(robot, 4.0, [{"at": 2.0, "dock": {"active": 6, "passive": 9, "port": 3}}])
    out = reconfigure.run_scenario(sc)
    (dock,) = out.events
    assert not dock.ok and "not on the host's robot" in dock.reason
    assert out.segments[-1].to_s == pytest.approx(4.0, abs=0.021)
    assert out.segments[-1].from_s <= 2.1  # the gait never paused


def test_a_dock_whose_latch_is_closed_is_refused_at_once():
    """Valid on paper (dock, undock, dock again), but the undock comes while the first dock
    still curls, so it fails and the second dock meets a closed latch: refused then."""
    sc = _scenario(LOOP_SNAKE, 9.0, [{"at": 2.0, **DOCK_6}, {"at": 3.0, "undock": {"module": 6}},
                                     {"at": 4.0, **DOCK_6}])
    first, undock, second = reconfigure.run_scenario(sc).events
    assert first.ok and not undock.ok and not second.ok
    assert undock.reason == "module 6's latch is already open"
    assert second.reason == "module 6's latch is already closed"


@pytest.mark.parametrize("event", [scenario.Event(4.0, "dock", 6, 1, 3),
                                   scenario.Event(4.0, "merge", 6)])
def test_a_dock_from_a_module_reported_silent_is_refused_at_once(event):
    """Module 6 lost power at 2 s; asked at 4 s (the host has heard of it), a guided dock or
    a merge from it is refused with what the host knows, and the gait walks on. (A scenario
    file with such an event is refused when loaded: this is the run's own check.)"""
    sc = _scenario(LOOP_SNAKE, 5.0, [{"at": 2.0, "kill": {"module": 6}}])
    with hidden_truth():
        out = reconfigure.run_scenario(dataclasses.replace(sc, events=(*sc.events, event)))
    kill, dock = out.events
    assert kill.ok and kill.rediscovered_s < 4.0 and not dock.ok
    assert dock.reason == ("the docking module 6 was reported silent (no power?) by the "
                           "host's last discovery")
    assert out.segments[-1].to_s == pytest.approx(5.0, abs=0.021)


def test_a_dock_asked_for_before_the_first_discovery_waits_for_it():
    """The controller needs the chain the host discovered: asked at 0.5 s, the curl starts
    once the first discovery is done (1.5 s of link time) and docks."""
    out = reconfigure.run_scenario(_scenario(LOOP_SNAKE, 9.0, [{"at": 0.5, **DOCK_6}]))
    (e,) = out.events
    assert e.ok and e.identified == "loop6"


def test_each_event_is_credited_to_the_discovery_that_shows_it():
    """An undock and a kill at the same moment: the latch is reported at once, the silence
    a period later; each event's times are those of the discovery that shows its change.
    A kill of a module that already left the host's robot is never credited, and says why."""
    sc = _scenario("quadruped", 6.0, [{"at": 3.0, "undock": {"module": 9}},
                                      {"at": 3.0, "kill": {"module": 3}},
                                      {"at": 5.0, "kill": {"module": 9}}])
    undock, kill, gone = reconfigure.run_scenario(sc).events
    assert undock.rediscovered_s < kill.detected_s < kill.rediscovered_s
    assert gone.ok and gone.detected_s is None and "not on the host's robot" in gone.reason


def test_a_snake_finds_a_module_it_was_not_told_of_docks_and_walks_the_merged_robot():
    """The merge (runs/merge.py): searched for and located by IR alone, with the plan, the
    layout, power and latch state hidden; the host then discovers nine modules."""
    base = scenario.load_scenario("snake-merges-module")
    with hidden_truth():
        out = reconfigure.Run(dataclasses.replace(base, seconds=100.0)).run()
    (e,) = out.events
    assert e.ok, e.reason
    assert e.at < e.done_s < e.detected_s < e.rediscovered_s < 100.0
    assert e.identified is None and e.gait_source == "synthesized"  # no catalog 9-chain
    merged = out.segments[-1]
    assert sorted(merged.modules) == list(range(1, 10)) and merged.from_s >= e.done_s
    assert out.validity.physical


def test_a_merge_from_a_module_off_the_hosts_robot_is_refused_at_once():
    robot = dict(LOOP_SNAKE) | {"spare": [{"id": 9, "position": [0.0, 0.5, 0.02]}]}
    sc = _scenario(robot, 4.0, [{"at": 2.0, "merge": {"module": 9}}])
    out = reconfigure.run_scenario(sc)
    (merge,) = out.events
    assert not merge.ok and "not on the host's robot" in merge.reason
    assert out.segments[-1].from_s <= 2.5 and out.segments[-1].to_s == pytest.approx(4.0,
                                                                                       abs=0.021)
