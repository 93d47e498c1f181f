"""The topology watch: modules that notice a change of their docks, a host that re-discovers.

Firmware side (`WatchModule`): once its power-up probes are done, every module looks at its
ports once per WATCH_PERIOD (phase fixed by its ID): its docked ports every round, the
others every WATCH_FREE_EVERY-th. A probe of a docked port is repeated up to WATCH_RETRIES
times, of any other port WATCH_FREE_RETRIES times (module.py has the arithmetic). A watch
probe carries its sender's ID and DOCKED flag, so the module that answers it learns what
its own probe would have told it: a passive port on which a probe came within the last
period counts as answered, and each dock costs one exchange per period, its active end's.
The passive end probes for itself when its active end's next probe fails to come
(WATCH_HEARD_SLACK). At the end of a round it compares its
*docked view* (ModuleFirmware.docked_view: port 1 when linked and latched, a passive port
when the answer there came with the DOCKED flag) with the view it last reported; when they
differ it sends `Changed(origin, view, silent)` through its up port (the port the last
GETADJLIST came in by), per-hop ARQ, and every module relays it through its own up port.
A stray IR link (two passive faces, an open active face passing a face) never enters a
docked view, so it never raises a report.

Host side (`Watch`): powers the network up at t = 0 and runs the paper's BUILDADJLIST
("start"); on a report it runs BUILDADJLIST again ("change"), in full. Reports that arrive
during a discovery start one more after it, unless the finished result already agrees with
them. Everything runs on the network's event clock, driven by `Watch.advance(t)` from the
physics loop; `advance(t, ahead)` lets the firmware run on to a time before which the
caller promises no change (the next IR snapshot): the same events, in fewer batches.

    watch = Watch(links0, module_ids, latched, loss=0.0, seed=0)
    for t in physics_times:
        for done in watch.advance(t): ...   # Rediscovered records
        watch.set_links(links_now); watch.set_latched(latched_now); watch.kill(m, at=t)

Longer than 500 lines, and WatchModule longer than 200, on purpose: the module's rounds,
probes, heard answers and reports are one state machine (split, its state would be shared
across files), and the host side (Watch) is what drives it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Set
from dataclasses import dataclass, field, replace

from conro_mj.physics.ir import HOST_ID, HOST_PORT, IRLinks
from conro_mj.robot import module as mod
from conro_mj.sense.discovery import DiscoveryResult, ListedModule, _result, build_adjlist
from conro_mj.sense.firmware import (
    AskAdjList,
    AskId,
    Changed,
    GetAdjList,
    GetId,
    HostFirmware,
    HostProgram,
    IdReply,
    LinkStats,
    Message,
    ModuleFirmware,
    Network,
    PortList,
)

__all__ = [
    "Rediscovered", "Report", "Watch", "WatchHost", "WatchModule", "WatchNetwork", "watch_phase",
]


def watch_phase(module_id: int) -> float:
    """Seconds into each WATCH_PERIOD at which module `module_id` starts its round."""
    return (module_id * mod.WATCH_PHASE_STEP) % 1.0 * mod.WATCH_PERIOD


class WatchModule(ModuleFirmware):
    """Module firmware with the topology watch: periodic re-probes, change reports, relays."""

    def __init__(self, node_id: int, net: Network):
        super().__init__(node_id, net)
        self.up_port: int | None = None  # the port the last GETADJLIST came in by
        self.reported: PortList | None = None  # the docked view last reported (or at start)
        self.rounds = 0
        self._slot = 0
        self._watching = False
        self._round: dict[int, IdReply | None] | None = None  # port -> answer this round
        self._attempts: dict[int, int] = {}
        self._deadline: dict[int, float] = {}  # port -> when its current attempt times out
        self._timer_at = math.inf  # when the round's one timer fires (inf: none armed)
        self._timer_token = 0
        self._again = False  # a round came due while one was running
        self._round_ports: tuple[int, ...] = self.ports
        self._relayed: dict[int, Changed] = {}  # origin -> last report sent on (loop guard)
        self._heard: dict[int, tuple[float, IdReply]] = {}  # port -> last watch probe on it
        self._latch_news = False  # the latch sensor changed: port 1 is looked at in earnest
        self._missed: set[int] = set()  # passive docks whose active end's probe did not come

    # receiving
    def handle(self, port: int, message: Message) -> None:
        if isinstance(message, GetAdjList):
            self.up_port = port
        if isinstance(message, Changed):
            self._report(message)
            if message.origin == self.local.get(port):
                self._recheck(port)
        else:
            super().handle(port, message)
            if isinstance(message, GetId) and message.origin is not None:
                self._hear(port, IdReply(message.origin, message.docked, watch=True))

    def _probe_done(self, port: int, node_id: int | None) -> None:
        super()._probe_done(port, node_id)
        if self.ready and not self._watching:
            self._watching = True
            self.reported = self.local_list()
            self._schedule_tick(self.net.now)

    # rounds
    def _schedule_tick(self, after: float) -> None:
        """The first round slot after `after` (slots counted as integers: no float drift)."""
        period, phase = mod.WATCH_PERIOD, watch_phase(self.id)
        self._slot = max(0, int((after - phase) // period) + 1)
        self.net.at(phase + self._slot * period, self.id, self._tick)

    def _tick(self) -> None:
        self._slot += 1
        self.net.at(watch_phase(self.id) + self._slot * mod.WATCH_PERIOD, self.id, self._tick)
        if self._round is not None:
            self._again = True
        else:
            self._start_round()

    def _start_round(self, ports: tuple[int, ...] | None = None, probe: bool = False) -> None:
        """Look at `ports` (default: the docked ports, those heard from within a period, the
        others every WATCH_FREE_EVERY-th round). A passive port on which a watch probe was
        heard within the last period counts as answered by it (the probe carried the
        prober's ID and DOCKED flag), so each dock costs one exchange per period, the one
        its active end makes; `probe` asks every port anyway."""
        self._round, self._again = {}, False
        round_, now = self._round, self.net.now
        fresh = {p: info for p, (t, info) in self._heard.items()
                 if p != mod.ACTIVE_PORT and now - t < mod.WATCH_PERIOD}
        if ports is None:
            every = self.rounds % mod.WATCH_FREE_EVERY == 0
            ports = tuple(p for p in self.ports if every or p in fresh
                          or self.reported[p - 1] is not None
                          or (p == mod.ACTIVE_PORT and self.latched()))
        self._round_ports = ports
        self.rounds += 1
        if not ports:
            self._round = None
            return
        heard = []
        for port in ports:
            if not probe and port in fresh:
                heard.append(port)
            else:
                self._attempts[port] = 0
                self._probe_once(port)
        for port in heard:
            self._resolved(port, fresh[port])
        if self._round is round_:
            self._arm()

    def _recheck(self, port: int) -> None:
        """Probe `port` now (a neighbour there reported a change, or this module's latch
        sensor changed), so that this end's view is current before the host's re-discovery
        asks for it (else a dock seen from one end only costs a second re-discovery)."""
        if self._round is None:
            self._start_round((port,), probe=True)
        elif port in self._round_ports:
            self._round.pop(port, None)  # probe it again in this round
            self._attempts[port] = 0
            self._probe_once(port)
            self._arm()
        else:
            self._again = True

    def _latch_changed(self) -> None:
        """The latch sensor changed: look at port 1 now, with a docked port's repeats (a
        latch that closed expects a dock there), and say so in the probe."""
        self._latch_news = True
        self._recheck(mod.ACTIVE_PORT)

    def _hear(self, port: int, info: IdReply) -> None:
        """A watch probe came in on `port`: what it says of its sender counts as that
        port's answer. If it differs from what this module holds (a new dock, an opened
        latch, a stray face), the port is looked at now, from that, without a frame."""
        now = self.net.now
        self._heard[port] = (now, info)
        if self._watching and port != mod.ACTIVE_PORT and info.docked:
            # the dock's active end probes once a period: if its next probe does not come,
            # this end looks for itself
            self.net.at(now + mod.WATCH_PERIOD + mod.WATCH_HEARD_SLACK, self.id,
                        lambda: self._expect(port, now))
        if not self._watching or (self.local.get(port) == info.id
                                  and self.docked_reply.get(port, False) == info.docked):
            return
        if self._round is None:
            self._start_round((port,))
        elif port in self._round_ports and port not in self._round:
            self._resolved(port, info)
        else:
            self._again = True

    def _expect(self, port: int, heard_at: float) -> None:
        """A period (and WATCH_HEARD_SLACK) after the last probe heard on a passive dock:
        unless another came since, probe that port (its active end is silent or gone)."""
        if self._heard[port][0] == heard_at and self.reported[port - 1] is not None:
            self._missed.add(port)
            self._recheck(port)

    def _probe_once(self, port: int) -> None:
        self._attempts[port] += 1
        end = self.net.send_raw(self.id, port, GetId(True, self.id, self.answers_docked(port)),
                                watch=True)
        self._deadline[port] = end + mod.WATCH_TIMEOUT

    def _arm(self) -> None:
        """One timer per round, at the earliest deadline of the ports still waiting (the
        attempts of one round usually share it: one event instead of one per probe)."""
        due = min((self._deadline[p] for p in self._round_ports if p not in self._round),
                  default=math.inf)
        if due < self._timer_at:
            self._timer_at = due
            self._timer_token += 1
            token = self._timer_token
            self.net.at(due, self.id, lambda: self._timeout(token))

    def _timeout(self, token: int) -> None:
        """Every port whose attempt has timed out: probe it again, or count it silent."""
        if token != self._timer_token:
            return
        self._timer_at = math.inf
        now, round_ = self.net.now, self._round
        for port in self._round_ports:
            if self._round is not round_:  # the round ended (and maybe a new one began)
                return
            if port in round_ or self._deadline[port] > now:
                continue
            if port in self._missed:  # its active end's probe already failed to come
                limit = mod.WATCH_MISSED_RETRIES
            elif self.reported[port - 1] is not None or (
                    port == mod.ACTIVE_PORT and self._latch_news):  # a dock is expected there
                limit = mod.WATCH_RETRIES
            else:
                limit = mod.WATCH_FREE_RETRIES
            if self._attempts[port] <= limit:
                self._probe_once(port)
            else:
                self._resolved(port, None)
        if self._round is round_:
            self._arm()

    def watch_answered(self, port: int, reply: IdReply) -> None:
        if self._round is None or port in self._round:
            return
        self._resolved(port, reply)

    def _resolved(self, port: int, reply: IdReply | None) -> None:
        """A port's answer (None: silent) counts at once (GETADJLIST is answered from it);
        the view is compared with the reported one when the round is over."""
        self._round[port] = reply
        self._missed.discard(port)
        self.local[port] = None if reply is None else reply.id
        self.docked_reply[port] = reply is not None and reply.docked
        if len(self._round) < len(self._round_ports):
            return
        view = self.local_list()
        old = self.reported
        silent = tuple(p for p in self._round_ports
                       if old[p - 1] is not None and self._round[p] is None)
        if mod.ACTIVE_PORT in self._round_ports:  # else the news waits for the next round
            self._latch_news = False
        self._round = None
        self._timer_at = math.inf
        self._timer_token += 1  # the round's timer, if still armed, finds nothing to do
        if view != old:
            self.reported = view
            self.net.stats.reports += 1
            self._report(Changed(self.id, view, silent), counted=True)
        if self._again:
            self._start_round()

    def _report(self, report: Changed, counted: bool = False) -> None:
        """Send a report (own or relayed) on through the up port, once per content."""
        if self._relayed.get(report.origin) == report:
            return  # came round a loop of stale up ports
        self._relayed[report.origin] = report
        if self.up_port is None:
            self.net.stats.reports_unroutable += 1
            return
        self.senders[self.up_port].send(report, counted=counted)


@dataclass(frozen=True)
class Report:
    """A change report as the host received it."""

    time_s: float
    report: Changed


@dataclass
class Rediscovered:
    """One completed (re)discovery.

    `reason`: "start" (power-up) or "change" (reports came); `reports`: the reports that
    triggered it, with arrival times; `messages`: those reports plus the discovery's messages
    (GETID, ID, GETADJLIST incl. repeats, ADJLIST; the watch's own probes are apart, in
    `LinkStats.watch_messages`; reports a result already agreed with are in `Watch.agreed`,
    reports that never arrived only in `LinkStats.reports`). `missing`: modules known
    before, not found now, that a neighbour reported silent (dead, or out of IR range);
    `left`: modules known before, not found now, that nobody reported silent (a latch
    opened while the faces still talk)."""

    started_s: float
    finished_s: float
    reason: str
    reports: list[Report]
    result: DiscoveryResult
    messages: int
    missing: list[int] = field(default_factory=list)
    left: list[int] = field(default_factory=list)


class WatchHost(HostFirmware):
    """The host with a Watch attached: change reports go to it, finished programs too.

    It watches its own cable as a module watches a docked port: once per WATCH_PERIOD
    (while no discovery is using the cable) a watch GETID, repeated up to WATCH_RETRIES
    times. When the answer changes (the module on the cable died, or another one is there)
    it reports to itself, as a module on the cable would: a CHANGED for the host, its
    port 1 silent if nothing answered."""

    def __init__(self, net: Network):
        super().__init__(net)
        self.watch: Watch | None = None
        self._cable: int | None = None  # the module last seen on the cable
        self._checking = False  # the periodic cable check has started
        self._attempts: int | None = None  # attempts of the check in progress (None: idle)
        self._token = 0

    def watch_cable(self, module_id: int | None) -> None:
        """Start the periodic cable check, `module_id` the module the start discovery found
        on the cable (a second call changes nothing)."""
        if not self._checking:
            self._cable, self._checking = module_id, True
            self.net.at(self.net.now + mod.WATCH_PERIOD, self.id, self._tick)

    def _tick(self) -> None:
        self.net.at(self.net.now + mod.WATCH_PERIOD, self.id, self._tick)
        if self._attempts is None and self._call is None:  # the cable is free
            self._attempts = 0
            self._check()

    def _check(self) -> None:
        self._attempts += 1
        self._token += 1
        token = self._token
        end = self.net.send_raw(self.id, HOST_PORT, GetId(True, self.id, False), watch=True)
        self.net.at(end + mod.WATCH_TIMEOUT, self.id, lambda: self._check_timeout(token))

    def _check_timeout(self, token: int) -> None:
        if token != self._token or self._attempts is None:
            return
        if self._attempts <= mod.WATCH_RETRIES:
            self._check()
        else:
            self._checked(None)

    def watch_answered(self, port: int, reply: IdReply) -> None:
        if self._attempts is not None:
            self._token += 1
            self._checked(reply.id)

    def _checked(self, module_id: int | None) -> None:
        self._attempts = None
        if module_id != self._cable and self.watch is not None:
            before, self._cable = self._cable, module_id
            silent = (HOST_PORT,) if module_id is None and before is not None else ()
            self.watch._on_report(Changed(HOST_ID, (module_id, None, None, None), silent))

    def handle(self, port: int, message: Message) -> None:
        if isinstance(message, Changed):
            if self.watch is not None:
                self.watch._on_report(message)
                if self._cut_off(message):  # the request (or its answer) cannot come
                    self._unreachable(retry=False)
        else:
            super().handle(port, message)

    def _cut_off(self, report: Changed) -> bool:
        """The current GETADJLIST's route leaves the reporting module by a port that went
        silent while docked (the watch's 15 silent attempts: the module there is dead or
        gone)."""
        call = self._call
        if not report.silent or not isinstance(call, AskAdjList):
            return False
        route = self.watch.route_to(report.origin)
        return route is not None and any(call.route[:len(route) + 1] == (*route, p)
                                         for p in report.silent)

    def _resume(self, value: object) -> None:
        super()._resume(value)
        if self.done and self.watch is not None:
            self.watch._on_finished()


class WatchNetwork(Network):
    """A Network whose modules run the topology watch. A module whose latch sensor changes
    looks at its port 1 at once (it does not wait for its round): a latch that opens is
    reported while the faces still touch and talk, so the host learns the module left
    rather than went silent."""

    module_class = WatchModule
    host_class = WatchHost

    def set_latched(self, ids: Iterable[int]) -> None:
        before = self.latched
        super().set_latched(ids)
        if before is None:
            return
        for m in sorted(before ^ self.latched):
            node = self.modules.get(m)
            if node is not None and node._watching:
                self.at(self.now, m, lambda node=node: node._latch_changed())


def cached(program: HostProgram, known: Mapping[int, PortList],
           routes: Mapping[int, tuple[int, ...]], fresh: Set[int]) -> HostProgram:
    """Run a discovery program, answering from `known` lists (id -> ports 1..4; the host's
    entry gives the module on its cable) every call for a module not in `fresh` that the
    search reaches by its known route: only the fresh modules, those never seen and those
    now reached another way are asked (so every module's up port stays on its route). The
    search itself (order, routes, C1) is the unchanged BUILDADJLIST on the mixed answers."""
    try:
        call = program.send(None)
        while True:
            if isinstance(call, AskId) and HOST_ID in known and HOST_ID not in fresh:
                value = known[HOST_ID][0]
            elif isinstance(call, AskAdjList) and call.s_id in known \
                    and call.s_id not in fresh and routes.get(call.s_id) == call.route:
                value = known[call.s_id]
            else:
                value = yield call
            call = program.send(value)
    except StopIteration as stop:
        return stop.value


def _agrees(result: DiscoveryResult, report: Changed) -> bool:
    """The result already shows what `report` says: the origin's list as reported, or the
    origin cut off from the robot (not found and nothing it lists was found)."""
    found = result.adjacency.get(report.origin)
    if report.origin in result.adjacency:
        return found == list(report.ports)
    return not any(i is not None and i in result.adjacency for i in report.ports)


class Watch:
    """A host that keeps its robot known: discovery at t = 0, again on each change report.

    `links0`: the IR links at t = 0; `latched`: the modules whose active latch is closed.
    Drive it with `advance(t)`; tell it about the world with `set_links`, `set_latched`,
    `kill` (each from the network's `now`, i.e. the last `advance` time).

    `incremental`: a re-discovery asks only the reporting modules, the modules reported
    silent and modules never seen; every other list comes from the last result (`cached`).
    Off: the paper's full BUILDADJLIST every time."""

    def __init__(self, links0: IRLinks, module_ids: Iterable[int], latched: Iterable[int],
                 loss: float = 0.0, seed: int = 0, incremental: bool = False):
        self.incremental = bool(incremental)
        self.net = WatchNetwork(links0, module_ids, loss, seed)
        self.net.host.watch = self
        self.net.set_latched(latched)
        self.known: DiscoveryResult | None = None  # the last finished discovery's result
        self.history: list[Rediscovered] = []
        self.reports: list[Report] = []  # every report received, in arrival order
        self.agreed: list[Report] = []  # reports the last result already agreed with
        self._done: list[Rediscovered] = []
        self._pending: list[Report] = []  # reports not yet answered by a discovery
        self._running: tuple[float, str, list[Report], list[ListedModule], LinkStats] | None
        self._running = None
        self._now = 0.0  # the last time advanced to
        self.net.power_up()
        self.net.at(0.0, 0, lambda: self._start("start", []))
        self._changed = True  # a change was told since (here: the start events)

    @property
    def now(self) -> float:
        """The world's time: the last `advance` time (the firmware may have run ahead)."""
        return self._now

    @property
    def busy(self) -> bool:
        """True while a discovery is running."""
        return self._running is not None

    def advance(self, t: float, ahead: float | None = None) -> list[Rediscovered]:
        """Run the firmware to sim time `t`; the discoveries completed by `t` since the last
        call, in order.

        `ahead`: the caller's promise that links, latches and power stay as they are until
        then; the firmware runs on to it now (one batch instead of one per control step:
        the same events at the same times) and keeps what finishes after `t` for the call
        that reaches it. A change told before a later `advance` applies from the
        firmware's `net.now`; ValueError if that is past the time advanced to (a promise
        broken)."""
        if not t >= self._now:
            raise ValueError(f"advance to {t} s: the watch is already at {self._now} s")
        if self._changed and self.net.now > t:
            raise ValueError(f"a change came for {t} s, but the firmware had run ahead to "
                             f"{self.net.now} s (advance's `ahead` promised no change)")
        changed, self._now, self._changed = self._changed, float(t), False
        until = t if ahead is None or ahead < t else ahead
        if changed or until > self.net.now:  # else the firmware already ran past `until`
            self.net.advance(max(self.net.now, until))
        if not self._done or self._done[0].finished_s > t:
            return []  # the common case between two IR snapshots: nothing to do
        k = 0
        while k < len(self._done) and self._done[k].finished_s <= t:
            k += 1
        done, self._done = self._done[:k], self._done[k:]
        return done

    def set_links(self, links: IRLinks) -> None:
        self._changed = True
        self.net.set_links(links)

    def set_latched(self, ids: Iterable[int]) -> None:
        self._changed = True
        self.net.set_latched(ids)

    def kill(self, module_id: int, at: float | None = None) -> None:
        self._changed = True
        self.net.kill(module_id, self.net.now if at is None else at)

    # host side
    def _start(self, reason: str, reports: list[Report]) -> None:
        modules: list[ListedModule] = []
        # the start counts the power-up probes too (its figures are run_discovery's)
        snapshot = LinkStats() if reason == "start" else replace(self.net.stats)  # a copy
        self._running = (self.net.now, reason, reports, modules, snapshot)
        program = build_adjlist(modules)
        if self.incremental and self.known is not None and reason == "change":
            known = {i: tuple(v) for i, v in self.known.adjacency.items() if v is not None}
            fresh = {r.report.origin for r in reports}
            for r in reports:  # the old neighbours where the view changed are asked too
                before = self.known.adjacency.get(r.report.origin) or [None] * 4
                fresh |= {b for b, now in zip(before, r.report.ports, strict=True)
                          if b != now} - {None, HOST_ID}
            program = cached(program, known, self.known.routes, fresh)
        self.net.host.start(program)

    def route_to(self, module_id: int) -> tuple[int, ...] | None:
        """The host's route to a module the running discovery has listed (else None)."""
        if self._running is None:
            return None
        return next((m.route for m in self._running[3] if m.id == module_id), None)

    def _on_report(self, report: Changed) -> None:
        rep = Report(self.net.now, report)
        self.reports.append(rep)
        if self._running is not None:
            self._pending.append(rep)
        elif self.known is not None and _agrees(self.known, report):
            self.agreed.append(rep)  # the last discovery already saw this change
        else:
            self._start("change", [rep])

    def _on_finished(self) -> None:
        started, reason, reports, modules, snapshot = self._running
        self._running = None
        result = _result(modules, self.net, since=snapshot, started=started)
        missing, left = self._gone(result, reports)
        done = Rediscovered(started, self.net.now, reason, reports, result,
                            len(reports) + result.messages, missing, left)
        self.known = result
        self.history.append(done)
        self._done.append(done)
        if reason == "start":
            self.net.host.watch_cable(result.adjacency.get(HOST_ID, [None])[0])
        pending, self._pending = self._pending, []
        unanswered = [r for r in pending if not _agrees(result, r.report)]
        self.agreed += [r for r in pending if r not in unanswered]
        if unanswered:
            self._start("change", unanswered)

    def _gone(self, result: DiscoveryResult, reports: list[Report]) -> tuple[list, list]:
        if self.known is None:
            return [], []
        silent = set()
        for r in reports:
            before = self.known.adjacency.get(r.report.origin) or [None] * 4
            silent |= {before[p - 1] for p in r.report.silent}
        gone = set(self.known.order) - set(result.order)
        return sorted(gone & silent), sorted(gone - silent)
