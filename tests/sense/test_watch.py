"""The firmware on a steppable clock and the topology watch (watch.py), on hand-made IR links
built from the catalog shapes' docks plus the host cable."""

from __future__ import annotations

import pytest

from conro_mj.physics.ir import HOST_ID, HOST_PORT, IRLinks
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.configuration import Connection
from conro_mj.sense.discovery import ListedModule, _result, build_adjlist, run_discovery
from conro_mj.sense.firmware import (
    Changed,
    Fault,
    Frame,
    GetId,
    IdReply,
    Network,
    frame_bytes,
)
from conro_mj.sense.watch import Watch, watch_phase

P = mod.WATCH_PERIOD


def assembly_links(a, drop=(), extra=()) -> IRLinks:
    """IRLinks of an assembly's docks (less those of active modules in `drop`), its host
    cable and `extra` ((module, port), (module, port)) pairs."""
    pairs = [((d.active, 1), (d.passive, d.port)) for d in a.docks if d.active not in drop]
    pairs.append(((HOST_ID, HOST_PORT), (a.host.module, a.host.port)))
    peer = {}
    for x, y in [*pairs, *extra]:
        peer[x], peer[y] = y, x
    return IRLinks(peer)


QUAD = shapes.quadruped()  # the paper's Fig. 9: 2, 7 spine; 3, 9 on 7; 1, 5 on 2
QUAD_IDS = [m.id for m in QUAD.modules]
LEG = 9  # docked into port 4 of module 7


def quad_watch(loss=0.0, seed=0, ids=QUAD_IDS, latched=None, extra=()):
    w = Watch(assembly_links(QUAD, extra=extra), ids,
              set(QUAD_IDS) if latched is None else latched, loss=loss, seed=seed)
    start = w.advance(5.0)
    assert [d.reason for d in start] == ["start"]
    assert start[0].result.order == [0, 2, 7, 3, 9, 1, 5]
    return w


def changes(done):
    return [d for d in done if d.reason == "change"]


def result_messages_bound(d) -> int:
    """A discovery on ready modules: the host's GETID and its ID, then a GETADJLIST and its
    ADJLIST per module found, each GETADJLIST at most 1 + E2E_RETRIES times."""
    n = len(d.result.order) - 1
    return len(d.reports) + 2 + 2 * n * (1 + mod.E2E_RETRIES)


# --- The steppable network -------------------------------------------------------------------
CHAIN = IRLinks({(0, 1): (5, 3), (5, 3): (0, 1), (5, 1): (6, 3), (6, 3): (5, 1)})


class TestNetwork:
    """Network on a steppable clock: advance, kill, set_links, frame sizes, stray links."""

    def test_advance_runs_discovery_like_run(self):
        ran = run_discovery(CHAIN, [5, 6])
        net = Network(CHAIN, [5, 6])
        modules: list[ListedModule] = []
        net.at(0.0, HOST_ID, lambda: net.host.start(build_adjlist(modules)))
        net.advance(0.3)
        assert net.now == 0.3 and not net.host.done  # free ports still being probed
        net.advance(10.0)
        assert net.now == 10.0 and net.host.done
        got = _result(modules, net)
        assert (got.order, got.messages, got.hops) == (ran.order, ran.messages, ran.hops)
        with pytest.raises(ValueError, match="already at"):
            net.advance(5.0)

    def test_kill_is_a_fault_and_set_links_keeps_frames_in_flight(self):
        a = run_discovery(CHAIN, [5, 6], dead=[Fault(6, after_s=0.0)])
        net = Network(CHAIN, [5, 6])
        net.kill(6, at=0.0)
        modules: list[ListedModule] = []
        net.run(build_adjlist(modules))
        assert _result(modules, net).adjacency == a.adjacency
        with pytest.raises(ValueError, match="not powered"):
            net.kill(8, at=1.0)
        # a frame already on its way when the link goes still arrives; later ones do not
        net = Network(CHAIN, [5, 6])
        net.advance(0.0)  # power-up GETIDs are on the air
        net.set_links(IRLinks({(0, 1): (5, 3), (5, 3): (0, 1)}))
        net.advance(0.02)
        # 5's GETID reached 6 (it left before), 6's answer was sent after: nowhere to go
        assert net.handled[6] == 1  # 5's GETID, 6's only frame
        net.advance(3.0)
        assert net.modules[5].local[1] is None and net.modules[6].local[3] is None

    def test_docked_flag_keeps_frame_sizes(self):
        o, i = mod.FRAME_OVERHEAD_BYTES, mod.ID_BYTES
        assert frame_bytes(Frame(IdReply(9, docked=True, watch=True))) == o + i
        assert frame_bytes(Frame(GetId(watch=True))) == o
        assert frame_bytes(Frame(GetId(watch=True, origin=9, docked=True))) == o + i  # as sent
        assert frame_bytes(Frame(Changed(9, (1, None, 2, None), (4,)), 1)) == o + 5 * i + 1

    def test_stray_links_are_probed_but_not_answered_as_docks(self):
        # a stray passive-passive link 3.4 - 1.4 and module 11's open active face on 5.3
        stray = [((3, 4), (1, 4)), ((11, 1), (5, 3))]
        links = assembly_links(QUAD, extra=stray)
        ids = [*QUAD_IDS, 11]
        every = run_discovery(links, ids)  # no latch information: every IR link counts
        assert every.adjacency[3][3] == 1 and every.adjacency[5][2] == 11 and 11 in every.order
        docks = run_discovery(links, ids, latched=QUAD_IDS)
        assert docks.adjacency[3] == [7, None, None, None] and 11 not in docks.order
        assert docks.connections() == run_discovery(assembly_links(QUAD), QUAD_IDS).connections()
        net = Network(links, ids)
        net.set_latched(QUAD_IDS)
        net.advance(2.0)
        assert net.modules[3].local[4] == 1 and net.modules[3].docked_view()[3] is None


def _scenario(seed):
    w = quad_watch(loss=0.3, seed=seed)
    w.set_links(assembly_links(QUAD, drop={LEG}))
    w.advance(8.0)
    w.kill(3, at=8.0)
    done = w.advance(14.0)
    return ([(d.started_s, d.finished_s, d.reason, d.reports, d.result.order, d.messages)
             for d in w.history], w.net.stats, done)


class TestDetection:
    """Watch: which changes are detected, how fast, and what each re-discovery reports."""

    @pytest.mark.parametrize("dt", [0.0, 0.13, 0.29, 0.41, 0.57])
    def test_leg_undock_is_detected_within_two_periods(self, dt):
        w = quad_watch()
        t = 5.0 + dt
        w.advance(t)
        w.set_links(assembly_links(QUAD, drop={LEG}))  # the leg fell away
        done = changes(w.advance(t + 2 * P + 1.0))
        assert len(done) == 1
        d = done[0]
        first = d.reports[0]
        assert first.report == Changed(7, (None, 3, 2, None), (4,))
        assert first.time_s - t <= 2 * P  # detection latency
        assert d.finished_s - t <= 2 * P + d.result.link_time_s
        assert d.result.order == [0, 2, 7, 3, 1, 5] and LEG not in d.result.adjacency
        assert d.result.not_reached == [LEG] and not d.result.missing
        assert d.missing == [LEG] and d.left == []
        # exactly: 1 report, host GETID + ID, a GETADJLIST and an ADJLIST for each of 5 modules
        assert d.messages == 1 + 2 + 2 * 5
        assert changes(w.advance(20.0)) == []  # and then quiet

    @pytest.mark.parametrize("seed", [0, 1, 2, 3])
    def test_leg_undock_at_30_percent_loss_is_detected_later(self, seed):
        w = quad_watch(loss=0.3, seed=seed)
        w.set_links(assembly_links(QUAD, drop={LEG}))
        done = changes(w.advance(15.0))
        assert done, "the undock was never reported"
        first = done[0].reports[0]
        # every docked port of 7 answers within 15 attempts (false silence 4e-5 per port-round)
        assert first.report.origin == 7 and first.report.silent == (4,)
        assert first.time_s - 5.0 <= 2 * P + 0.5  # the report's hops may need ARQ repeats
        last = done[-1].result
        assert last.order[:3] == [0, 2, 7] and sorted(last.order) == [0, 1, 2, 3, 5, 7]
        assert done[-1].missing == [LEG] or done[0].missing == [LEG]
        for d in done:
            assert d.messages <= result_messages_bound(d)

    def test_killed_module_is_missing_not_unlatched(self):
        w = quad_watch()
        w.kill(3, at=5.2)
        done = changes(w.advance(8.0))
        assert len(done) == 1
        d = done[0]
        assert [r.report for r in d.reports] == [Changed(7, (None, None, 2, 9), (2,))]
        assert d.missing == [3] and d.left == []
        assert d.result.order == [0, 2, 7, 9, 1, 5] and d.result.not_reached == []
        assert d.reports[0].time_s - 5.2 <= 2 * P

    @pytest.mark.parametrize("after", [0.15, 0.05])
    def test_a_module_dying_during_a_rediscovery_does_not_stall_it(self, after):
        """7 dies while the host re-discovers after the leg's undock: the request for 3 (or
        7) through it ends when module 2's watch reports 7's port silent, or when 2 answers
        UNREACHABLE, not after the host's end-to-end time-outs (10 s each, twice); the next
        re-discovery finds 7 missing and 3 cut off."""
        w = quad_watch()
        w.set_links(assembly_links(QUAD, drop={LEG}))
        t = 5.0
        while not w.busy:
            t = round(t + 0.01, 2)
            w.advance(t)
        kill = t + after
        w.advance(kill)
        w.kill(7, at=kill)
        done = changes(w.advance(kill + 4.0))
        assert done[0].finished_s - kill < 2 * P + 0.5  # a report's latency, not a time-out
        assert done[-1].result.order == [0, 2, 1, 5]
        assert 7 in done[-1].missing
        assert {3, 7} <= {m for d in done for m in d.missing + d.left}

    @pytest.mark.parametrize("loss", [0.0, 0.3])
    def test_the_module_on_the_host_cable_dying_is_noticed_by_the_host(self, loss):
        """No module is left to report it: the host's own cable check (a watch probe of its
        port once a period) goes silent, and the re-discovery finds nothing on the cable,
        the cable module missing and every other one cut off; then quiet."""
        w = quad_watch(loss=loss)
        w.kill(2, at=5.3)  # 2 holds the host cable
        done = changes(w.advance(5.3 + 4 * P))
        assert len(done) == 1
        d = done[0]
        assert [r.report for r in d.reports] == [Changed(HOST_ID, (None,) * 4, (HOST_PORT,))]
        assert d.reports[0].time_s - 5.3 <= 2 * P + 0.5
        assert d.result.order == [HOST_ID] and d.missing == [2]
        assert sorted(d.left) == [1, 3, 5, 7, 9]
        assert changes(w.advance(20.0)) == []

    def test_opened_latch_is_left_not_missing(self):
        # the leg's latch opens, its face still touches: the IR link stays, the dock goes
        w = quad_watch()
        w.set_latched(set(QUAD_IDS) - {LEG})
        done = changes(w.advance(9.0))
        # both ends report (9 through the face that still talks), neither reports silence; a
        # relay re-probes the port a neighbour's report came in by at once, so the one
        # re-discovery sees both ends and the later report agrees with it
        assert {r.report for r in w.reports} == {Changed(9, (None,) * 4, ()),
                                                 Changed(7, (None, 3, 2, None), ())}
        assert len(done) == 1 and w.agreed == w.reports[1:]
        assert done[0].result.order == [0, 2, 7, 3, 1, 5] and not done[0].result.notes
        assert done[0].left == [LEG] and done[0].missing == []
        assert done[0].messages == 1 + 2 + 2 * 5

    def test_flickering_stray_links_raise_no_rediscovery(self):
        # two passive faces (3.4, 1.4) and an open active face (spare module 11) on 5.3 come and
        # go every 0.1 s for 20 s at 30% loss
        stray = [((3, 4), (1, 4)), ((11, 1), (5, 3))]
        ids = [*QUAD_IDS, 11]
        w = quad_watch(loss=0.3, seed=7, ids=ids)
        on, off = assembly_links(QUAD, extra=stray), assembly_links(QUAD)
        for k in range(200):
            w.set_links(on if k % 2 == 0 else off)
            assert changes(w.advance(5.0 + 0.1 * (k + 1))) == []
        assert w.reports == [] and w.net.stats.reports == 0
        assert w.net.stats.watch_messages > 1000  # the watch was probing all along

    def test_latched_dock_closes_a_loop(self):
        snake = shapes.snake(6, host=(1, 2))  # 1 (tail, host cable on 2) ... 6 (head)
        ids = [m.id for m in snake.modules]
        w = Watch(assembly_links(snake), ids, latched=set(ids) - {6})
        assert [d.reason for d in w.advance(5.0)] == ["start"]
        loop = assembly_links(snake, extra=[((6, 1), (1, 3))])
        w.set_links(loop)  # the head's open face reaches the tail: probed, not a dock
        assert changes(w.advance(8.0)) == []
        w.set_latched(ids)  # the latch closes
        done = changes(w.advance(11.0))
        assert done
        assert done[0].reports[0].time_s - 8.0 <= 2 * P
        new = Connection(6, 1, 1, 3)
        assert new in done[-1].result.connections()
        assert len(done[-1].result.connections()) == 6 and not done[-1].result.notes
        for d in done:
            assert d.messages <= result_messages_bound(d)

    def test_same_seed_same_events(self):
        a, b, c = _scenario(5), _scenario(5), _scenario(6)
        assert a[:2] == b[:2]
        assert a[:2] != c[:2]
        assert any(3 in d.missing for d in a[2])

    def test_watch_phases_are_spread(self):
        phases = sorted(watch_phase(i) for i in QUAD_IDS)
        assert all(0 <= p < P for p in phases)
        assert min(b - a for a, b in zip(phases, phases[1:], strict=False)) > 0.02

    def test_each_rediscovery_counts_its_own_retries(self):
        w = Watch(assembly_links(QUAD), QUAD_IDS, set(QUAD_IDS), loss=0.3, seed=4)
        start = w.advance(5.0)
        w.set_links(assembly_links(QUAD, drop={LEG}))
        done = start + w.advance(12.0)
        assert len(done) > 1 and sum(d.result.retries for d in done) > 0
        for d in done:  # each counts from a copy of the network's counters at its start
            s = d.result.stats
            assert d.result.retries == s.retries == (s.link_retries + s.probe_retries
                                                     - s.idle_probe_retries + s.e2e_retries)
        total = w.net.stats
        assert sum(d.result.retries for d in done) <= total.retries
        assert total.retries == (total.link_retries + total.probe_retries
                                 - total.idle_probe_retries + total.e2e_retries)


# --- Incremental re-discovery -------------------------------------------------------------------
def _final(incremental, change, loss=0.0, seed=0):
    w = Watch(assembly_links(QUAD), QUAD_IDS, set(QUAD_IDS), loss=loss, seed=seed,
              incremental=incremental)
    w.advance(5.0)
    change(w)
    return changes(w.advance(12.0))


class TestIncremental:
    """Watch's incremental re-discovery against a full one."""

    @pytest.mark.parametrize("loss, seed", [(0.0, 0), (0.3, 4)])
    @pytest.mark.parametrize("name, change", [
        ("undock", lambda w: w.set_links(assembly_links(QUAD, drop={LEG}))),
        ("kill", lambda w: w.kill(3, at=5.0)),
        ("latch", lambda w: w.set_latched(set(QUAD_IDS) - {LEG})),
    ])
    def test_incremental_finds_what_full_finds_with_fewer_messages(self, name, change, loss, seed):
        full, inc = _final(False, change, loss, seed), _final(True, change, loss, seed)
        assert full and inc
        a, b = full[-1].result, inc[-1].result
        assert (a.order, a.adjacency) == (b.order, b.adjacency)
        assert (a.C1 == b.C1).all()
        assert (full[-1].missing, full[-1].left) == (inc[-1].missing, inc[-1].left)
        assert sum(d.messages for d in inc) < sum(d.messages for d in full)
        # one report (the latch: 9's; 7's agrees later), then only 7 is asked: GETADJLIST,
        # ADJLIST (for the latch 9 is fresh too, but 7 no longer leads to it)
        assert [d.messages for d in inc] == [1 + 2]

    def test_incremental_asks_a_new_module_beyond_the_changed_port(self):
        snake = shapes.snake(4, host=(1, 2))
        ids = [m.id for m in snake.modules]
        w = Watch(assembly_links(snake, drop={3}), ids, latched=set(ids) - {3},
                  incremental=True)
        w.advance(5.0)
        assert w.known.order == [0, 1, 2, 3]
        w.set_links(assembly_links(snake))  # module 3 docks onto 4's port 3
        w.set_latched(ids)
        done = changes(w.advance(9.0))
        assert done[-1].result.order == [0, 1, 2, 3, 4] and done[-1].result.complete
        assert Connection(3, 1, 4, 3) in done[-1].result.connections()
        # 3 reports; 3 and the new 4 are asked; 4's own report (if it had an up port in time)
        # agrees with what the re-discovery found
        assert [d.messages for d in done] == [1 + 2 + 2] and not done[0].result.notes
        assert [r.report.origin for r in w.agreed] + [4] * w.net.stats.reports_unroutable == [4]

    def test_incremental_refreshes_up_ports_when_routes_change(self):
        # a closed loop 1..6 (head 6 latched into the tail's port 3), then the dock 3 -> 4 opens
        # and its link goes: 4, 5, 6 are now reached the other way round, so they are asked
        # (new routes; 4 is also 3's old neighbour) and their up ports follow; a later death of
        # 5 is then reported by 6 through its new up port (the old one led to 5).
        snake = shapes.snake(6, host=(1, 2))
        ids = [m.id for m in snake.modules]
        loop = [((6, 1), (1, 3))]
        w = Watch(assembly_links(snake, extra=loop), ids, latched=ids, incremental=True)
        w.advance(5.0)
        assert w.known.order == [0, 1, 2, 3, 4, 5, 6] and len(w.known.connections()) == 6
        w.set_links(assembly_links(snake, drop={3}, extra=loop))
        w.set_latched(set(ids) - {3})
        done = changes(w.advance(9.0))
        assert done[-1].result.order == [0, 1, 2, 3, 6, 5, 4]
        assert done[-1].result.routes[4] == (1, 3, 3, 3)
        assert w.net.modules[6].up_port == 1 and w.net.modules[5].up_port == 1
        assert done[0].messages == 1 + 2 * 4  # 3's report; 3, 6, 5, 4 asked; 1, 2 from cache
        # 4 (the passive end) sees its port 3 silent only when 3's next probe fails to come:
        # its own report then costs one small re-discovery (it and 3 asked), no more
        assert [d.reports[0].report.origin for d in done[1:]] in ([], [4])
        assert all(d.messages <= 1 + 2 * 2 for d in done[1:])
        w.kill(5, at=9.0)
        done = changes(w.advance(13.0))
        assert done and done[-1].missing == [5]
        assert done[-1].result.order == [0, 1, 2, 3, 6]


# --- One exchange per dock --------------------------------------------------------------------
def _watch_frames(w, t0, t1):
    """(sender, port, payload) of every watch frame sent in [t0, t1)."""
    return [(e.sender[0], e.sender[1], e.frame.payload) for e in w.net.trace
            if t0 <= e.start < t1 and getattr(e.frame.payload, "watch", False)]


class TestOneExchangePerDock:
    """Watch's traffic: one exchange per dock a period, free ports once a round."""

    def test_each_dock_costs_one_exchange_per_period_made_by_its_active_end(self):
        w = quad_watch()
        w.net.trace = []
        w.advance(5.0 + 10 * P)
        frames = _watch_frames(w, 5.0, 5.0 + 10 * P)
        probes = [(m, p, f) for m, p, f in frames if isinstance(f, GetId)]
        docked_passive = {(d.passive, d.port) for d in QUAD.docks}
        # passive ends of docks never probe them: the active end's probe is their answer
        assert not [x for x in probes if x[:2] in docked_passive]
        for d in QUAD.docks:  # each active end probes its port 1 once a period, and says who
            mine = [f for m, p, f in probes if (m, p) == (d.active, 1)]
            assert len(mine) == 10
            assert all(f.origin == d.active and f.docked for f in mine)
        # and the passive ends still hold both the ID and the DOCKED flag of their active end
        for d in QUAD.docks:
            assert w.net.modules[d.passive].docked_view()[d.port - 1] == d.active

    @pytest.mark.parametrize("dt", [0.6, 0.81, 1.03])
    def test_passive_end_notices_a_silent_active_end(self, dt):
        # the leg 9 (active end of its dock into 7.4) dies: only 7 can tell, by 9's probes
        # no longer coming
        w = quad_watch()
        w.net.trace = []
        t = 5.0 + dt
        w.advance(t)
        last = max(e.start for e in w.net.trace if e.sender == (LEG, 1))
        w.kill(LEG, at=t)
        done = changes(w.advance(t + 3.0))
        assert done and done[0].missing == [LEG]
        first = done[0].reports[0]
        assert first.report == Changed(7, (None, 3, 2, None), (4,))
        attempts = (1 + mod.WATCH_MISSED_RETRIES) * (
            frame_bytes(Frame(GetId(True, origin=7))) * mod.IR_BITS_PER_BYTE / mod.IR_BIT_RATE
            + mod.WATCH_TIMEOUT)
        assert first.time_s - last <= P + mod.WATCH_HEARD_SLACK + attempts + 0.05
        assert first.time_s - t <= 2 * P

    def test_free_ports_get_one_attempt_a_free_round(self):
        w = quad_watch(latched={d.active for d in QUAD.docks})  # as latches.latched says
        w.net.trace = []
        w.advance(5.0 + 4 * mod.WATCH_FREE_EVERY * P)
        free = {(m.id, p) for m in QUAD.modules for p in mod.PORTS} - {
            x for d in QUAD.docks for x in ((d.active, 1), (d.passive, d.port))} - {
            (QUAD.host.module, QUAD.host.port)}
        sent = [(m, p) for m, p, f in _watch_frames(w, 5.0, w.now) if isinstance(f, GetId)
                and (m, p) in free]
        for port in free:  # one probe per WATCH_FREE_EVERY rounds, no repeats into silence
            assert 3 <= sent.count(port) <= 5


# --- Running ahead ------------------------------------------------------------------------
def _stepped(ahead: bool):
    w = quad_watch(loss=0.2, seed=3)
    w.net.trace = []
    seen = []
    for k in range(1, 401):  # 8 s at 20 ms; the links change at 5 Hz, the leg drops at 6 s,
        t = 5.0 + 0.02 * k  # 3 dies at 9 s
        if not ahead:  # the reference: the firmware exactly at t when the world changes
            seen += [(t, d.finished_s, d.result.order) for d in w.advance(t)]
        if k % 10 == 0:
            w.set_links(assembly_links(QUAD, drop={LEG} if k >= 50 else ()))
        if k == 200:
            w.kill(3, at=t)
        if ahead:  # told the change, then on to just before the next one
            nxt = 5.0 + 0.02 * (10 * (k // 10 + 1)) - 1e-6
            done = w.advance(t, min(nxt, 9.0 - 1e-6) if k < 200 else nxt)
            seen += [(t, d.finished_s, d.result.order) for d in done]
    end = 5.0 + 0.02 * 400
    return seen, [(e.start, e.sender, e.kind, e.lost) for e in w.net.trace if e.start <= end]


class TestRunningAhead:
    """Watch.advance(..., ahead=): running ahead changes nothing but when the work is done."""

    def test_running_ahead_changes_nothing_but_when_the_work_is_done(self):
        stepped, ahead = _stepped(False), _stepped(True)
        assert stepped == ahead
        assert [order for *_, order in stepped[0]][-1] == [0, 2, 7, 1, 5]  # no 9, no 3
        for t, finished, _ in stepped[0]:  # each result handed over at the first step after
            assert finished <= t < finished + 0.02 + 1e-9

    def test_a_change_after_running_ahead_is_refused(self):
        w = quad_watch()
        w.advance(5.02, ahead=5.5)
        w.set_links(assembly_links(QUAD, drop={LEG}))
        with pytest.raises(ValueError, match="run ahead"):
            w.advance(5.04)
        with pytest.raises(ValueError, match="already at"):
            w.advance(5.0)
