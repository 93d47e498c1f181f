"""A run in which the shape changes: physics, IR, firmware and the host's reactions on one clock.

Every control period (module.SERVO_COMMAND_PERIOD) the scenario's due events act on the
physics (through `world.World`: a latch opened, power cut, a guided dock's latch closed), the
IR layer's links and each module's latch sensor go to the firmware (every IR_PERIOD_S), the
firmware runs up to the same simulated time (watch.Watch), and each completed re-discovery
is identified. When the robot on the host's cable is another shape than the one walking, the
host switches to that shape's gait (catalog or synthesized) through a ramp. The host knows
only what discovery and the change reports tell it; the guided dock hears IR strengths, its
latch's switch and those reports: neither reads the layout, power or latch state (a test
hides them).

Longer than 500 lines, and Run longer than 200, on purpose: the run's loop, its events and
the host's reactions share one clock and one state (the gait in effect, the open changes,
a dock in progress); the guided dock and the outcome types are apart in this file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from conro_mj.control import catalog as cat
from conro_mj.control import docking
from conro_mj.control.aim import Aim, chain_between
from conro_mj.control.gait import (
    MONITOR_PERIOD,
    TIPPED_DEG,
    Gait,
    heading_vector,
    tilt_deg,
)
from conro_mj.errors import InputError
from conro_mj.physics import latches
from conro_mj.physics.ir import HOST_ID, HOST_PORT
from conro_mj.physics.sim import Sim
from conro_mj.physics.validity import Validity
from conro_mj.robot import module as mod
from conro_mj.runs import pipeline
from conro_mj.runs.leave import away_gait, away_heading
from conro_mj.runs.scenario import Event, Scenario
from conro_mj.runs.world import IR_PERIOD_S, World
from conro_mj.sense.observe import Observer
from conro_mj.topology import graphs
from conro_mj.topology import identification as ident

__all__ = [
    "BEFORE_FIRST_DISCOVERY", "EventOutcome", "GuidedDock", "IR_PERIOD_S", "Outcome", "Run",
    "SWITCH_RAMP_S", "Segment", "run_scenario", "summary_lines",
]

SWITCH_RAMP_S = 1.0  # s over which the targets blend from the old gait into the new one
# the firmware runs ahead to this much before the next IR snapshot or event (the control
# step that takes them is at or after their time, to float rounding)
_AHEAD_MARGIN_S = 1e-6

# why an undetected event was not: its change may already be in the first discovery's lists
BEFORE_FIRST_DISCOVERY = ("before the host's first discovery had ended, which shows the robot "
                          "as each module's list was gathered; no report came after it")


@dataclass
class EventOutcome:
    """What became of one scenario event. Times are on the run's clock (s since it began):
    `detected_s` when the host first heard of the change, `rediscovered_s` when the discovery
    after it finished; `identified` the robot then found (None: unknown to the catalog)."""

    at: float
    kind: str
    module: int
    ok: bool = False
    done_s: float | None = None  # when the change happened physically (a dock: when it latched)
    detected_s: float | None = None
    rediscovered_s: float | None = None
    identified: str | None = None
    gait_source: str | None = None
    reason: str | None = None

    def to_json(self) -> dict:
        r = {k: getattr(self, k) for k in ("at", "kind", "module", "ok", "done_s", "detected_s",
                                            "rediscovered_s", "identified", "gait_source",
                                            "reason")}
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in r.items()}


@dataclass
class Segment:
    """A stretch of the run under one gait: its distance along that gait's heading (m, the
    centre of mass of the modules it drives) and whether they tipped."""

    from_s: float
    to_s: float
    identified: str | None
    gait_source: str
    distance_m: float = 0.0
    tipped: bool = False
    modules: list[int] = field(default_factory=list)
    displacement_m: float = 0.0  # total horizontal displacement of that centre of mass
    robot_length_m: float = 0.0  # the driven robot's footprint_length at the segment's start
    validity: Validity = field(default_factory=Validity)  # worst cases over the segment
    reversed: bool = False  # the gait played backwards (backing away from a dropped part)

    def to_json(self) -> dict:
        return {"from_s": round(self.from_s, 4), "to_s": round(self.to_s, 4),
                "identified": self.identified, "gait_source": self.gait_source,
                "distance_m": round(self.distance_m, 4),
                "displacement_m": round(self.displacement_m, 4),
                "robot_length_m": round(self.robot_length_m, 4), "tipped": self.tipped,
                "modules": self.modules, "reversed": self.reversed} | self.validity.to_json()


@dataclass
class Outcome:
    """A whole scenario run: the events' outcomes, the gait segments, every re-discovery."""

    scenario: Scenario
    events: list[EventOutcome]
    segments: list[Segment]
    rediscoveries: list = field(default_factory=list, repr=False)
    gone: list[int] = field(default_factory=list)
    missing: list[int] = field(default_factory=list)
    recording: str | None = None
    validity: Validity = field(default_factory=Validity)  # over the whole run after settling
    video: str | None = None

    @property
    def tipped(self) -> bool:
        return any(s.tipped for s in self.segments)

    def to_json(self) -> dict:
        return {"scenario": self.scenario.name, "events": [e.to_json() for e in self.events],
                "segments": [s.to_json() for s in self.segments], "tipped": self.tipped,
                "gone": self.gone, "missing": self.missing, "recording": self.recording,
                "video": self.video, "validity": self.validity.to_json()}


@dataclass
class _Running:
    """The gait in effect: from when, through which mapping, blending from `start` targets."""

    gait: Gait
    mapping: dict[int, str]
    source: str
    identified: str | None
    since: float
    start: np.ndarray
    segment: Segment
    heading: np.ndarray
    com0: np.ndarray
    acts: np.ndarray | None = None  # the mapping's actuators in the scene `acts_of` had
    acts_of: object = None
    steering: object = None  # a Steering controller driving the gait closed loop, if any
    observer: object = None  # what the host hears of the mapped modules' sensors


class Run:
    """One scenario on one clock. `step()` advances one control period; `run()` to the end.
    `on_control(run, t)` is called every control period; `trace` keeps the firmware's frames."""

    def __init__(self, scenario: Scenario, catalog: ident.Catalog | None = None,
                 on_control=None, trace: bool = False):
        pipeline.require_host(scenario.assembly)
        self.scenario = scenario
        self.catalog = cat.load_catalog() if catalog is None else catalog
        self.on_control = on_control
        # the physics and the firmware; `trace` keeps every frame sent (for the recording)
        self.world = World(scenario.assembly, scenario.seed, scenario.friction,
                           scenario.loss, trace)
        self.sim: Sim = self.world.sim  # (the same object across rebuilds)
        self.t0 = self.sim.time
        self.outcomes = [EventOutcome(e.at, e.kind, e.module) for e in scenario.events]
        self.pending = list(zip(scenario.events, self.outcomes, strict=True))  # in time order
        self._open: list[EventOutcome] = []  # changes done, waiting for the host to react
        self.running: _Running | None = None
        self.segments: list[Segment] = []
        self.rediscoveries: list = []
        self.known = None  # the configuration the host walks with
        self.gone: set[int] = set()
        self.missing: set[int] = set()
        self._steps = self.sim.control_steps
        self._next_monitor = MONITOR_PERIOD
        self.docking: GuidedDock | None = None
        self._paused = None  # (gait, mapping, source, name) to walk with after a guided dock
        self._resume_at = math.inf
        self._validity = Validity()  # worst cases before the current segment began

    @property
    def links(self):
        """The IR layer's latest snapshot."""
        return self.world.links

    @property
    def watch(self):
        """The firmware (sense.watch.Watch)."""
        return self.world.watch

    @property
    def time(self) -> float:
        """Run time: simulated seconds since the run began (after settling)."""
        return self.sim.time - self.t0

    # --- the loop -----------------------------------------------------------------------
    def run(self) -> Outcome:
        end = self.scenario.seconds
        while self.time < end - 1e-9:
            self.step()
        for e, out in self.pending:  # a guided dock held the clock past them, or they
            # waited for the host's first discovery
            out.reason = ("not run: the run ended before the host's first discovery, which "
                          f"a {e.kind} waits for" if self.known is None else
                          "not run: the run ended while a guided dock held the clock")
        for out in self.outcomes:  # a reason says why an event was not detected
            if out.ok and out.detected_s is not None and out.reason == BEFORE_FIRST_DISCOVERY:
                out.reason = None
            elif out.ok and out.detected_s is None and out.reason is None:
                out.reason = "the run ended before a report of it reached the host"
        if self.running is not None:
            self._close_segment(self.running)
            for out in self._open:  # heard of, but the robot the host walks is unchanged
                if out.detected_s is not None:
                    out.identified, out.gait_source = (self.running.identified,
                                                       self.running.source)
        return Outcome(self.scenario, self.outcomes, self.segments, self.rediscoveries,
                       sorted(self.gone), sorted(self.missing),
                       validity=self._validity.worst(self.sim.validity()))

    def step(self) -> None:
        """One control period: due events, the world's news, the gait's targets, physics."""
        t = self.time
        for item in [p for p in self.pending if p[0].at <= t + 1e-9]:
            if item[0].kind in ("dock", "merge") and self.known is None:
                continue  # M's controller needs the chain: it waits for the first discovery
            if item in self.pending:  # (a guided dock run meanwhile may have applied it)
                self.pending.remove(item)
                self._apply(*item)
        if self.time >= self.scenario.seconds - 1e-9:  # a guided dock used up the run
            return
        if (self.running is None and self.docking is None and self._paused is not None
                and self.time >= self._resume_at):
            # a dock latched but the host saw no change in time: walk on as before
            spec, self._paused = self._paused, None
            self.running = self._begin(*spec, self.time)
        self._sense()
        if self.running is not None:
            self._drive(self.running, self.time)
        self._physics(self._steps)

    def _sense(self) -> None:
        """IR snapshots and latch sensors to the firmware, the firmware up to now, finished
        discoveries to the host."""
        t = self.time
        for found in self.world.sense(t, self._quiet_until()):
            self._react(found, t)

    def _quiet_until(self) -> float | None:
        """Until when nothing can change the firmware's world (a little before the next IR
        snapshot or event), so it may run ahead; None during a guided dock (its latch may
        close at any control step)."""
        if self.docking is not None:
            return None
        nxt = self.world.next_ir
        if self.pending:
            nxt = min(nxt, self.pending[0][0].at)
        return nxt - _AHEAD_MARGIN_S

    def _physics(self, steps: int) -> None:
        """The hook, `steps` physics steps, the tilt monitor."""
        if self.on_control is not None:
            self.on_control(self, self.time)
        self.sim.step(steps)
        if self.time + 1e-9 >= self._next_monitor and self.running is not None:
            self._monitor(self.running)
            self._next_monitor += MONITOR_PERIOD

    def tick(self) -> None:
        """One control period of the world while a dock or merge drives the joints."""
        self._tick(self._steps)

    def _tick(self, steps: int) -> None:
        """One control period of the world without the gait (a guided dock drives): other
        due events still happen on time (a dock waits for the one running)."""
        t = self.time
        due = [(e, out) for e, out in self.pending
               if e.at <= t + 1e-9 and e.kind not in ("dock", "merge")]
        for e, out in due:
            self.pending.remove((e, out))
            self._apply(e, out)
        self._sense()
        self._physics(steps)

    # --- events -------------------------------------------------------------------------
    def _apply(self, e: Event, out: EventOutcome) -> None:
        t = self.time
        if self.known is None:
            out.reason = BEFORE_FIRST_DISCOVERY
        elif e.kind in ("undock", "kill") and e.module not in self.known.modules:
            out.reason = (f"module {e.module} is not on the host's robot (as last discovered): "
                          "the host cannot see this change")
        try:
            if e.kind == "undock":
                self.world.undock(e.module)
                self._changed(out, t)
            elif e.kind == "kill":
                self.world.kill(e.module, t)
                self._changed(out, t)
            elif e.kind == "merge":
                self._start_merge(e, out)
            else:
                self._start_docking(e, out, t)
        except latches.LatchError as err:
            out.ok, out.reason = False, str(err)

    def _changed(self, out: EventOutcome, t: float) -> None:
        """A physical change just happened (the World told the firmware): it waits for the
        host to hear of it."""
        out.ok, out.done_s = True, t
        self._open.append(out)

    def _start_docking(self, e: Event, out: EventOutcome, t: float) -> None:
        """A guided dock, run to its end on the run's clock (the gait pauses meanwhile; the
        firmware, the IR layer, the recording and other due events go on). Refused at once
        when the docking module's latch sensor reads closed, or the host's last discovery
        shows the docking or the target module silent, or the target off its robot."""
        reason = self._refusal(e.module, e.passive)
        if reason is not None:
            out.ok, out.reason = False, reason
            return
        self._dock_with(GuidedDock(self, e), out,
                        lambda: self.world.latch(e.module, e.passive, e.port))

    def _refusal(self, module: int, target: int | None) -> str | None:
        """Why a dock from `module` is refused at once, from what the host knows (None: it is
        not): a module the last discovery reported silent, one off the host's robot (a guided
        dock's target; a merge's own module, as a guided dock's may be a spare), or the
        docking module's own latch sensor reading closed."""
        named = [(module, "the docking module")]
        if target is not None:
            named.append((target, "the target module"))
        for m, who in named:
            if m in self.missing:
                return f"{who} {m} was reported silent (no power?) by the host's last discovery"
        if target is not None and target not in self.known.modules:
            return (f"the target module {target} is not on the host's robot as last "
                    "discovered: the host knows no chain to it")
        if target is None and module not in self.known.modules:
            return f"module {module} is not on the host's robot as last discovered"
        if self.world.latch_sensor(module):
            return f"module {module}'s latch is already closed"
        return None

    def _dock_with(self, controller, out: EventOutcome, latch) -> None:
        """Run a dock's `controller` (run() -> (ok, reason)) with the gait paused; when it
        ends ok, `latch()` closes the latch (LatchError: why it cannot)."""
        self._pause()
        self.docking = controller
        try:
            ok, reason = controller.run()
        finally:
            self.docking = None
        if ok:
            try:
                latch()
                self._changed(out, self.time)
                # the host's next gait comes with the re-discovery; if none shows a change
                # within three probe periods, the interrupted gait goes on
                self._resume_at = self.time + 3 * mod.WATCH_PERIOD
                return
            except latches.LatchError as err:
                ok, reason = False, str(err)
        out.ok, out.reason = False, reason
        self._walk_on()

    def _pause(self) -> None:
        """The gait stops (its segment closes) until a dock in progress ends."""
        if self.running is not None:
            r = self.running
            self._close_segment(r)
            self.running = None
            self._paused = (r.gait, r.mapping, r.source, r.identified)

    def _walk_on(self) -> None:
        """After a dock that did not latch: the paused gait goes on, if the run does."""
        if (self._paused is not None and self.running is None
                and self.time < self.scenario.seconds - 1e-9):
            spec, self._paused = self._paused, None
            self.running = self._begin(*spec, self.time)

    def _start_merge(self, e: Event, out: EventOutcome) -> None:
        """A merge, run to its end on the run's clock: module M's free active face searches
        for another robot by IR, crawls to it with the host's gait and docks onto the face it
        found (runs/merge.py); the latch closes on whichever passive face the IR pair then
        links to. The host learns of the new robot by re-discovery, as after any dock."""
        from conro_mj.runs.merge import Merge

        reason = self._refusal(e.module, None)
        if reason is not None:
            out.ok, out.reason = False, reason
            return
        r = self.running
        walking = (r.gait, r.mapping) if r is not None else (
            self._paused[:2] if self._paused is not None else None)
        if walking is None:
            out.ok, out.reason = False, "the host has no gait to crawl with"
            return
        try:
            merge = Merge(self, e.module, *walking)
        except ValueError as err:
            out.ok, out.reason = False, str(err)
            return
        self._dock_with(merge, out, lambda: self.world.latch_found(e.module))

    # --- the host -----------------------------------------------------------------------
    def _react(self, found, t: float) -> None:
        """A discovery finished: identify it; switch gaits when the shape changed."""
        self.rediscoveries.append(found)
        result = found.result
        config = result.configuration()
        heard = found.reports[0].time_s if found.reports else found.started_s
        answered = [out for out in self._open
                    if out.done_s <= heard + 1e-9 and _shows(self.known, config, out)]
        for out in answered:  # when the host first heard of it
            if out.detected_s is None:
                out.detected_s = heard
        self._account(found, config)
        if self.known is not None and _same(config, self.known):
            for out in answered:  # nothing changed yet for the host: wait for the next one
                out.rediscovered_s = found.finished_s
            # e.g. undocked and docked again; not within the wait after a latch closed (a
            # discovery that began before the latch cannot show the new dock)
            if (self.running is None and self.docking is None and self._paused is not None
                    and t >= self._resume_at):
                spec, self._paused = self._paused, None
                self.running = self._begin(*spec, t)
            return
        for out in answered:
            out.rediscovered_s = found.finished_s
            self._open.remove(out)
        before, self.known = self.known, config
        if self.running is not None:
            self._close_segment(self.running)
            self.running = None
        if not config.modules:  # nothing answers on the host's cable: nothing to walk
            for out in answered:
                out.identified, out.gait_source = None, None
            return
        who = ident.identify(result, self.catalog, down=self.sim.tilt())
        gait, mapping, source = pipeline.choose_gait(result, who)
        for out in answered:
            out.identified, out.gait_source = who.match, source
        if self.docking is None:  # a guided dock holds the joints until it ends
            self.running = self._begin(gait, mapping, source, who.match, t)
            self._paused = None
            left = (set(before.modules) - set(config.modules)) & self.gone if before else set()
            if left and not gait.rolls:
                self._steer_away(self.running, result, before, left)
        else:  # the gait to walk with once the dock ends
            self._paused = (gait, mapping, source, who.match)

    def _account(self, found, config) -> None:
        """Who is no longer on the host's robot, and why: `missing` if it went silent or is
        cut off behind a module that did (reachable before only through it), `gone` if it
        left (a latch opened on the way to it)."""
        silent = set(found.missing) | set(found.result.missing)
        if self.known is None:
            self.missing |= silent
            return
        vanished = set(self.known.modules) - set(config.modules)
        host = self.known.anchor[0] if self.known.anchor is not None else None
        reach = set()
        if host is not None and host not in silent:  # the old robot without the silent
            g = graphs.connectivity_graph(self.known)
            g.remove_nodes_from(silent)
            reach = nx.node_connected_component(g, host)
        self.missing |= (vanished & silent) | (vanished - reach)
        self.gone |= (vanished & reach) - silent - self.missing

    # --- gaits --------------------------------------------------------------------------
    def _begin(self, gait: Gait, mapping: dict[int, str], source: str, name, t: float
               ) -> _Running:
        sim = self.sim
        ref = next(m for m, r in mapping.items() if r == gait.heading_role)
        try:
            heading = heading_vector(sim, ref, gait.heading_deg, gait.rolls)
        except InputError:  # the heading module stands on end: no distance along a heading
            heading = np.zeros(3)
        mods = list(mapping)
        self._validity = self._validity.worst(sim.validity())
        sim.reset_validity()  # each segment reports its own worst cases
        seg = Segment(t, t, name, source, modules=sorted(mods),
                      robot_length_m=pipeline.robot_length(sim, mapping, gait))
        self.segments.append(seg)
        acts = np.array([sim.robot.modules[m].actuator[j] for m in mods for j in mod.JOINTS])
        return _Running(gait, dict(mapping), source, name, t, sim.targets()[acts], seg, heading,
                        sim.com(mods))

    def _drive(self, r: _Running, t: float) -> None:
        if r.acts_of is not self.sim.robot:  # a rebuilt scene keeps modules, not indices
            r.acts = np.array([self.sim.robot.modules[m].actuator[j] for m in r.mapping
                               for j in mod.JOINTS])
            if r.steering is not None and r.acts_of is not None:
                r.observer = Observer(self.sim, list(r.mapping))  # its sensors' new bodies
            r.acts_of = self.sim.robot
        if r.steering is not None:
            want = np.asarray(r.steering.act(r.observer.observe()), dtype=float).reshape(-1)
        else:
            g = r.gait.targets(t - r.since, r.mapping)
            want = np.array([g[m][j] for m in r.mapping for j in mod.JOINTS])
        acts = r.acts
        a = min(1.0, (t - r.since) / SWITCH_RAMP_S)
        self.sim.set_target_array(acts, (1 - a) * r.start + a * want)

    def _steer_away(self, r: _Running, result, before, left: set[int]) -> None:
        """Drive the new gait closed loop (runs/steer.py: the bench calibration of the new
        shape, then heading hold on the modules' sensors) towards the heading that points
        away from the modules that `left`, from where they were on the robot `before` (the
        host's last discovered structure): it walks away from what it dropped instead of
        pushing it, turning as it walks (never in place: the part lies beside it), or backing
        away (runs/leave.py)."""
        from conro_mj.control.steering import Steering
        from conro_mj.runs import steer
        from conro_mj.topology.enumerate import from_configuration

        gait, mapping = r.gait, r.mapping
        down = self.sim.tilt()
        lateral = steer.sides(result, gait, mapping, down)
        r.observer = Observer(self.sim, list(mapping))
        first = r.observer.observe()
        angles = {m: tuple(first.angles[k]) for k, m in enumerate(first.modules)}
        heading = away_heading(before, gait, mapping, left, down, angles)
        shape = from_configuration(result.configuration(), host=None)

        def calibrated(g: Gait):
            return steer.bench_calibration(shape, g, mapping, lateral, self.scenario.friction,
                                           source=r.source, spins=False)

        gait, calibration, r.segment.reversed = away_gait(gait, heading, calibrated)
        r.gait = gait  # the gait in effect (a dock resumes it)
        r.steering = Steering(gait, mapping, calibration, heading_deg=heading,
                              sides=lateral, base=pipeline.base_controller(gait, mapping,
                                                                           r.source),
                              turn_in_place=False)  # a spin would sweep the part beside it
        r.steering.start(first)

    def _monitor(self, r: _Running) -> None:
        sim = self.sim
        bodies = [sim.robot.modules[m].body["body"] for m in r.mapping]
        r.segment.tipped |= tilt_deg(sim.data.xmat[bodies], r.gait.rolls) > TIPPED_DEG

    def _close_segment(self, r: _Running) -> None:
        moved = self.sim.com(list(r.mapping)) - r.com0
        moved[2] = 0.0
        r.segment.distance_m = float(moved @ r.heading)
        r.segment.displacement_m = float(np.linalg.norm(moved))
        r.segment.to_s = self.time
        r.segment.validity = self.sim.validity()


class _Clocked:
    """The sim as the docking controller drives it: stepping it runs the run's whole world
    (firmware, IR, recording) on the one clock; everything else is the sim's."""

    def __init__(self, run: Run):
        self._run = run

    def __getattr__(self, name):
        return getattr(self._run.sim, name)

    def step(self, n: int = 1) -> None:
        per = self._run._steps
        for _ in range(max(1, round(n / per))):
            self._run._tick(per)
            broken = self._run.docking.broken() if self._run.docking is not None else None
            if broken:
                raise _DockAborted(broken)


class _DockAborted(Exception):
    """An event during a guided dock made it pointless (its message says which)."""


class GuidedDock:
    """A dock event: module M brings its active face to port p of module T, guided by IR.

    Which modules bend comes from what the host discovered (the chain from T to M in the
    known configuration), never from the plan. A chain whose servos can lift it into a
    standing rectangle curls in pitch (docking.standing_curl_stages: it stands, a flat ring
    cannot; with 0.22 N*m servos only a 6-chain's 2L x L fits) and the approach moves the
    pitch joints of M and the two modules behind it; any other chain of 3 or more curls flat
    (docking.curl_targets), is aimed by the known configuration's kinematics on the angles
    its modules report (control/aim.py, every yaw of the chain), and the approach moves the
    three yaws nearest M; anything else approaches with M's neighbours' yaws only. Beyond
    the aim, the controller reads IR strengths only."""

    def __init__(self, run: Run, e: Event):
        self.world, self.event = run, e
        self.chain = chain_between(run.known, e.passive, e.module) if run.known is not None else []
        self._since = run.time

    def broken(self) -> str | None:
        """Why the approach cannot go on, as the host hears it: a change report that reached
        it since the approach began from a module of the chain (its docked view changed: a
        latch opened, a neighbour fell silent) or naming one as silent; or None."""
        r, e = self.world, self.event
        involved = set(self.chain) | {e.module, e.passive}
        before = r.known.ports() if r.known is not None else {}
        if r.known is not None and r.known.anchor is not None:  # the host's own cable
            before[HOST_ID] = [None] * 4
            before[HOST_ID][HOST_PORT - 1] = r.known.anchor[0]
        for rep in r.world.reports_since(self._since):
            c = rep.report
            silent = {before.get(c.origin, [None] * 4)[p - 1] for p in c.silent} - {None}
            if silent & involved:
                return (f"module {min(silent & involved)} of the chain fell silent during the "
                        f"approach (reported by module {c.origin} at {rep.time_s:.2f} s)")
            if c.origin in involved:
                return (f"module {c.origin} of the chain reported a changed dock during the "
                        f"approach at {rep.time_s:.2f} s: the chain broke")
        return None

    def _read(self):
        e = self.event
        return self.world.world.ir_reader(e.module, e.passive, e.port)()

    def heard(self) -> float:
        """What M's active-face receiver hears of the target's emitter now (recording)."""
        e = self.event
        return self.world.world.heard(e.module, e.passive, e.port)

    def _latched(self) -> bool:
        e = self.event
        return self.world.world.latch_can_close(e.module, e.passive, e.port)

    def _ramp(self, seconds: float, goal: dict[int, dict[str, float]]) -> None:
        sim, clocked = self.world.sim, _Clocked(self.world)
        now = sim.targets()
        start = {m: {j: float(now[sim.robot.modules[m].actuator[j]]) for j in js}
                 for m, js in goal.items()}
        t0 = sim.time
        while sim.time - t0 < seconds + 0.5 - 1e-9 and (
                self.world.time < self.world.scenario.seconds - 1e-9):
            f = min(1.0, (sim.time - t0) / seconds) if seconds > 0 else 1.0
            self.world.sim.set_targets({m: {j: start[m][j] + f * (v - start[m][j])
                                          for j, v in js.items()} for m, js in goal.items()})
            clocked.step(self.world._steps)

    def run(self) -> tuple[bool, str]:
        """Curl, then climb the IR strength until the latch tolerance holds, time runs out
        or the chain breaks: (ok, reason if not)."""
        try:
            return self._run()
        except _DockAborted as stop:
            return False, str(stop)

    def _run(self) -> tuple[bool, str]:
        e, chain = self.event, self.chain
        end = self.world.scenario.seconds
        limit = self.world.scenario.dock_timeout_s
        params = docking.DockParams(timeout_s=limit)
        aim = None
        standing = docking.standing_curl_stages(chain)  # None where no rectangle fits
        if standing:
            for seconds, pitch in standing:
                self._ramp(seconds, {m: {"yaw": 0.0, "pitch": v} for m, v in pitch.items()}
                           | {m: {"yaw": 0.0} for m in chain if m not in pitch})
            joints = [(m, "pitch") for m in chain[::-1][:3]]
            params = docking.DockParams(timeout_s=limit, scan_deg=1.0, step_deg=1.0)
        elif len(chain) > 2:
            self._ramp(mod.CURL_SECONDS, docking.curl_targets(chain))
            joints = [(m, "yaw") for m in chain[::-1][:3]]
            aim = self._aim([(m, "yaw") for m in chain])
        else:
            near = [e.module] + sorted(_neighbours(self.world.known, e.module))[:2]
            joints = [(m, "yaw") for m in near if m in self.world.sim.robot.modules]
        if self.world.time >= end - 1e-9:
            return False, "the run ended during the curl"
        # no longer than the run has left
        params = dataclasses.replace(params, timeout_s=min(params.timeout_s,
                                                           end - self.world.time))
        result = docking.dock(_Clocked(self.world), joints, self._read, self._latched, params,
                              aim)
        return result.ok, result.reason

    def _aim(self, joints) -> Aim:
        """Aiming by the kinematics of the host's known configuration, on the angles the
        chain's modules report."""
        e = self.event
        return Aim(self.world.known, e.module, e.passive, e.port, tuple(joints),
                   lambda: self.world.world.joint_angles(self.chain))


def _neighbours(config, module: int) -> set[int]:
    if config is None or module not in config.modules:
        return set()
    return set(graphs.connectivity_graph(config).neighbors(module))


def _shows(before, config, out: EventOutcome) -> bool:
    """`config` shows the event's change against `before` (the host's last robot): a killed
    module gone, an undocked one's port 1 freed (or it gone), a dock made. So a discovery
    that began before a change, or was made for another change, is not credited with it,
    nor is a first discovery (it has nothing to compare with)."""
    if before is None:
        return False
    if out.kind in ("dock", "merge"):  # (the docking module may join the robot: a spare)
        return _port1_docked(config, out.module) and not _port1_docked(before, out.module)
    if out.module not in before.modules:
        return False
    if out.kind == "kill":
        return out.module not in config.modules
    return _port1_docked(before, out.module) and not _port1_docked(config, out.module)


def _port1_docked(config, module: int) -> bool:
    return config.ports().get(module, [None])[mod.ACTIVE_PORT - 1] is not None


def _same(a, b) -> bool:
    """Two configurations with the same modules and the same docks."""
    def docks(c):
        return {tuple(sorted(((x.a, x.port_a), (x.b, x.port_b)))) for x in c.connections}
    return set(a.modules) == set(b.modules) and docks(a) == docks(b)


def run_scenario(scenario: Scenario, catalog: ident.Catalog | None = None,
                 on_control=None) -> Outcome:
    """Run a scenario to its end (see Run)."""
    return Run(scenario, catalog, on_control).run()


def summary_lines(outcome: Outcome) -> list[str]:
    """The lines `conro-mj reconfigure` prints."""
    lines = []
    for e in outcome.events:
        what = f"{e.kind} module {e.module} at {e.at:g} s"
        if not e.ok:
            lines.append(f"{what}: failed ({e.reason})")
            continue
        if e.detected_s is None:
            why = f" ({e.reason})" if e.reason else ""
            lines.append(f"{what}: done at {e.done_s:.2f} s; no report reached the host{why}")
            continue
        det = f"at {e.detected_s:.2f} s"
        red = "" if e.rediscovered_s is None else f", re-discovered at {e.rediscovered_s:.2f} s"
        if e.gait_source is None and e.rediscovered_s is not None:
            now = "nothing answers on the host's cable: no robot to walk"
        else:
            found = "unknown shape" if e.identified is None else e.identified
            now = f"now {found} ({e.gait_source or '-'} gait)"
        lines.append(f"{what}: detected {det}{red}; {now}")
    for s in outcome.segments:
        name = s.identified or "unknown shape"
        lines.append(f"{s.from_s:6.2f}-{s.to_s:6.2f} s  {name} ({s.gait_source}): "
                     f"{s.distance_m:.3f} m along its heading, {s.displacement_m:.3f} m in all"
                     f"{' (backing away: its gait played backwards)' if s.reversed else ''}"
                     f"{'  TIPPED' if s.tipped else ''}"
                     f"{'' if s.validity.physical else '  NOT PHYSICAL'}")
    if not outcome.segments:
        lines.append("no gait ran: the host finished no discovery of a robot it could walk")
    if outcome.gone:
        lines.append(f"gone (left the host's robot): {outcome.gone}")
    if outcome.missing:
        lines.append(f"missing (silent, or cut off behind a silent module): {outcome.missing}")
    if outcome.recording:
        lines.append(f"recording: {outcome.recording}  (open with: rerun {outcome.recording})")
    return lines
