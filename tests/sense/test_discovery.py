"""Discovery (the paper's Sec. 4) on hand-made IR links: Fig. 9, random trees, loops, faults.

FIG9_* are typed from the paper block by block in tests/paper.py (not computed by the code
under test), so the MuJoCo-IR version of the Fig. 9 test can reuse them.
"""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conro_mj.physics.ir import HOST_ID, HOST_PORT, IRLinks
from conro_mj.robot import module as mod
from conro_mj.robot.configuration import BELLY_UP, Configuration, Connection
from conro_mj.sense.discovery import differences, pair_ports, run_discovery
from conro_mj.sense.firmware import (
    MAX_ID,
    Changed,
    Fault,
    Frame,
    GetAdjList,
    GetId,
    Network,
    frame_bytes,
    transmit_time,
)
from tests.paper import FIG9_C1, FIG9_C2, FIG9_DOCKS, FIG9_HOST, FIG9_IDS, FIG9_ORDER, P_EQ1, S


def make_links(conf: Configuration, host: tuple[int, int] | None,
               extra=()) -> IRLinks:
    """IRLinks for every belly-down connection of `conf`, the host cable and `extra` pairs."""
    pairs = [((c.a, c.port_a), (c.b, c.port_b)) for c in conf.connections
             if c.orientation != BELLY_UP]
    if host is not None:
        pairs.append(((HOST_ID, HOST_PORT), host))
    peer = {}
    for a, b in [*pairs, *extra]:
        peer[a], peer[b] = b, a
    return IRLinks(peer)


def plan(ids, docks, orientation=None) -> Configuration:
    """A plan: docks (active module, passive module, passive port), all belly-down unless
    `orientation` maps an active module to another orientation."""
    orientation = orientation or {}
    conns = tuple(Connection(a, 1, b, p, orientation.get(a, "belly-down")) for a, b, p in docks)
    return Configuration(dict.fromkeys(ids, "conro"), conns)


FIG9_PLAN = plan(FIG9_IDS, FIG9_DOCKS)


def fig9(**kw):
    return run_discovery(make_links(FIG9_PLAN, FIG9_HOST), FIG9_IDS, **kw)


def with_host(conf: Configuration, host: tuple[int, int]) -> dict:
    """The adjacency lists discovery should report: the plan's plus the host cable."""
    adj = {m: list(v) for m, v in conf.ports().items()}
    adj[host[0]][host[1] - 1] = HOST_ID
    adj[HOST_ID] = [host[0], None, None, None]
    return adj


def s_entries(c: np.ndarray) -> int:
    """Number of port-to-port entries: all ones outside the diagonal P blocks."""
    return int(c.sum()) - (c.shape[0] // 4) * int(P_EQ1.sum())


class TestFig9:
    """run_discovery on the paper's Fig. 9: order, C1, C2, counts, trace, JSON."""

    def test_fig9_order_and_matrices_equal_the_paper(self):
        r = fig9()
        assert r.complete and not r.missing and not r.notes
        assert r.order == FIG9_ORDER
        np.testing.assert_array_equal(r.C1, FIG9_C1)
        np.testing.assert_array_equal(r.C2, FIG9_C2)
        np.testing.assert_array_equal(r.C2, FIG9_C1[4:, 4:])  # the paper: C2 is C1 less the host
        assert r.adjacency == with_host(FIG9_PLAN, FIG9_HOST)
        assert r.adjacency[2] == [7, 1, 0, 5]  # Fig. 9.b

    def test_fig9_counts_and_link_time(self):
        r = fig9()
        # 25 GETIDs (24 module ports + host), 12 IDs (each linked port end), 6 GETADJLIST, 6 ADJLIST
        assert r.messages == 25 + 12 + 6 + 6
        # GETADJLIST / ADJLIST travel 1 hop to 2, 2 hops to 7, 3 and 9, 2 hops to 1 and 5
        assert r.hops == 25 + 12 + 2 * (1 + 2 + 3 + 3 + 2 + 2)
        free_ports = 24 - 11
        # nothing is lost: no retries; the repeated GETIDs into free ports are probes, apart
        assert r.retries == 0
        assert r.probes == r.stats.idle_probe_retries == free_ports * mod.MAX_RETRIES
        # a free port is known free after 1 + MAX_RETRIES timeouts; the rest is the search
        assert (1 + mod.MAX_RETRIES) * mod.MESSAGE_TIMEOUT < r.link_time_s < 3.0
        # source routes learnt by the search: the ports each request takes from the host
        assert r.routes == {0: (), 2: (1,), 7: (1, 1), 3: (1, 1, 2), 9: (1, 1, 4), 1: (1, 2),
                            5: (1, 4)}

    def test_trace_records_every_frame(self):
        r = fig9(loss=0.3, seed=1, trace=True)
        assert len(r.trace) == r.stats.frames
        assert sum(e.lost for e in r.trace) == r.stats.lost
        assert {e.kind for e in r.trace} == {"GetId", "IdReply", "GetAdjList", "AdjList", "Ack"}
        assert all(e.receiver is None for e in r.trace if e.sender == (7, 1))  # 7's free port
        assert fig9().trace == []

    def test_result_json_and_configuration(self):
        r = fig9()
        d = r.to_json()
        assert {"order", "adjacency", "C1", "C2", "messages", "hops", "retries", "link_time_s",
                "complete"} <= d.keys()
        assert json.loads(json.dumps(d))["adjacency"]["7"] == [None, 3, 2, 9]
        assert d["C1"] == FIG9_C1.tolist()
        conf = r.configuration()
        assert conf.order == tuple(FIG9_ORDER[1:])
        assert conf.ports() == FIG9_PLAN.ports()
        assert differences(FIG9_PLAN, conf) == []


# --- Random trees --------------------------------------------------------------------------------
@st.composite
def trees(draw, max_modules: int = 30):
    """A random tree plan (random IDs, random passive ports) and a random free host port."""
    n = draw(st.integers(1, max_modules))
    ids = draw(st.lists(st.integers(1, MAX_ID), min_size=n, max_size=n, unique=True))
    free = {ids[0]: [2, 3, 4]}
    docks = []
    for child in ids[1:]:
        parent = draw(st.sampled_from([m for m, ports in free.items() if ports]))
        port = draw(st.sampled_from(free[parent]))
        free[parent].remove(port)
        free[child] = [2, 3, 4]
        docks.append((child, parent, port))
    conf = plan(ids, docks)
    open_ports = [(ids[0], 1)] + [(m, p) for m, ports in free.items() for p in ports]
    return conf, open_ports


def permutation(order_a, order_b) -> np.ndarray:
    """Q with (Q C_a Q^T) = C_b when module orders are `order_a` and `order_b`."""
    n = len(order_a)
    q = np.zeros((4 * n, 4 * n), dtype=int)
    where_a = {m: i for i, m in enumerate(order_a)}
    for ib, m in enumerate(order_b):
        for p in range(4):
            q[4 * ib + p, 4 * where_a[m] + p] = 1
    return q


FAST = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


class TestRandomTrees:
    """run_discovery on random trees: the plan's adjacency, C2 permuted by the host port."""

    @FAST
    @given(trees(), st.data())
    def test_random_tree_adjacency_equals_plan(self, tree, data):
        conf, open_ports = tree
        host = data.draw(st.sampled_from(open_ports))
        r = run_discovery(make_links(conf, host), conf.modules)
        assert r.complete
        assert sorted(r.order[1:]) == sorted(conf.modules) and len(set(r.order)) == len(r.order)
        assert r.adjacency == with_host(conf, host)
        assert r.configuration().ports() == conf.ports()
        assert differences(conf, r.configuration()) == []
        assert s_entries(r.C2) == 2 * len(conf.connections)

    @FAST
    @given(trees(), st.data())
    def test_two_host_ports_give_permuted_c2(self, tree, data):
        conf, open_ports = tree
        h1, h2 = data.draw(st.lists(st.sampled_from(open_ports), min_size=2, max_size=2,
                                    unique=True))
        a = run_discovery(make_links(conf, h1), conf.modules)
        b = run_discovery(make_links(conf, h2), conf.modules)
        q = permutation(a.order[1:], b.order[1:])
        np.testing.assert_array_equal(q @ a.C2 @ q.T, b.C2)


class TestLoopsAndDoubleDocks:
    """run_discovery on rings and on two docks between the same two modules."""

    def test_ring_of_six_is_discovered_once_each(self):
        ids = [11, 12, 13, 14, 15, 16]
        ring = plan(ids, [(ids[k], ids[(k + 1) % 6], 3) for k in range(6)])
        r = run_discovery(make_links(ring, (11, 2)), ids)
        assert r.complete and r.order[0] == 0 and sorted(r.order[1:]) == ids
        assert r.order == [0, 11, 12, 13, 14, 15, 16]
        assert r.adjacency == with_host(ring, (11, 2))
        assert s_entries(r.C2) == 12
        assert r.configuration().ports() == ring.ports()

    def test_two_docks_between_two_modules_give_exactly_two_s_entries(self):
        # 4.1 into 8.2 and 8.1 into 4.3: the pair closes a loop of two
        twin = plan([4, 8], [(4, 8, 2), (8, 4, 3)])
        r = run_discovery(make_links(twin, (4, 2)), [4, 8])
        assert r.order == [0, 4, 8]
        block = r.C2[0:4, 4:8]
        np.testing.assert_array_equal(block, S(1, 2) + S(3, 1))
        np.testing.assert_array_equal(r.C2[4:8, 0:4], block.T)
        assert s_entries(r.C2) == 4  # two entries each way
        assert r.configuration().ports() == twin.ports()


class TestPairPorts:
    """pair_ports: which faces of two modules see each other."""

    def test_pair_ports_is_deterministic(self):
        assert pair_ports([1, 3], [1, 2]) == [(1, 2), (3, 1)]
        assert pair_ports([3], [1]) == [(3, 1)]
        assert pair_ports([1], [1]) == [(1, 1)]  # active faces aligned (not a dock)
        assert pair_ports([2], [4]) == [(2, 4)]  # passive faces aligned
        assert pair_ports([4, 2], [3, 2]) == [(2, 2), (4, 3)]
        assert pair_ports([2, 3], [4]) == [(2, 4)]


def random_tree(rng: np.random.Generator, n: int) -> Configuration:
    """A seeded random tree plan of `n` modules with random IDs and passive ports."""
    ids = [int(i) for i in rng.choice(np.arange(1, MAX_ID + 1), size=n, replace=False)]
    free = {ids[0]: [2, 3, 4]}
    docks = []
    for child in ids[1:]:
        parent = rng.choice([m for m, ports in free.items() if ports])
        port = free[parent].pop(int(rng.integers(len(free[parent]))))
        free[child] = [2, 3, 4]
        docks.append((child, int(parent), port))
    return plan(ids, docks)


class TestLossAndFaults:
    """run_discovery under message loss and dead modules: same result or partial, never hangs."""

    @pytest.mark.parametrize("seed", range(4))
    def test_thirty_percent_loss_gives_the_same_result(self, seed):
        base = fig9()
        r = fig9(loss=0.3, seed=seed)
        assert r.complete and r.order == base.order
        np.testing.assert_array_equal(r.C1, base.C1)
        assert r.stats.lost > 0 and r.retries > base.retries
        assert r.stats.dropped == 0
        assert r.stats.frames == (r.hops + r.stats.link_retries + r.stats.probe_retries
                                  + r.stats.acks)
        # each first transmission is repeated at most MAX_RETRIES times
        assert r.stats.link_retries + r.stats.probe_retries <= mod.MAX_RETRIES * r.hops

    @settings(max_examples=25, deadline=None)
    @given(trees(), st.data(), st.integers(0, 2**32 - 1))
    def test_thirty_percent_loss_on_random_trees(self, tree, data, seed):
        conf, open_ports = tree
        links = make_links(conf, data.draw(st.sampled_from(open_ports)))
        base = run_discovery(links, conf.modules)
        r = run_discovery(links, conf.modules, loss=0.3, seed=seed)
        assert r.complete and r.order == base.order and r.adjacency == base.adjacency
        np.testing.assert_array_equal(r.C1, base.C1)
        assert r.stats.e2e_retries <= mod.E2E_RETRIES * len(conf.modules)

    @pytest.mark.parametrize("seed", range(3))
    def test_thirty_module_tree_at_thirty_percent_loss(self, seed):
        conf = random_tree(np.random.default_rng(seed), 30)
        links = make_links(conf, (conf.order[0], 1))
        base = run_discovery(links, conf.modules)
        r = run_discovery(links, conf.modules, loss=0.3, seed=seed)
        assert base.complete and r.complete and r.order == base.order
        assert r.adjacency == base.adjacency == with_host(conf, (conf.order[0], 1))
        np.testing.assert_array_equal(r.C1, base.C1)
        assert 0 < r.stats.link_retries <= mod.MAX_RETRIES * r.hops
        assert r.stats.dropped == 0

    def test_same_seed_same_counts(self):
        a, b, c = fig9(loss=0.3, seed=7), fig9(loss=0.3, seed=7), fig9(loss=0.3, seed=8)
        assert a.to_json() == b.to_json() and a.stats == b.stats
        assert a.stats != c.stats

    def test_module_dead_mid_discovery_gives_partial_result(self):
        base = fig9()
        # 7 answers its neighbours' GETIDs at power-up, then dies before the host asks for its list
        r = fig9(dead={7: 0.5})
        assert not r.complete and r.missing == [7]
        assert r.order == [0, 2, 7, 1, 5]
        assert r.adjacency[7] is None and r.adjacency[2] == [7, 1, 0, 5]
        assert any("module 7" in n for n in r.notes)
        net = Network(make_links(FIG9_PLAN, FIG9_HOST), FIG9_IDS)
        bound = base.link_time_s + (mod.E2E_RETRIES + 1) * net.e2e_timeout(2)
        assert r.link_time_s <= bound
        assert s_entries(r.C2) == 2 * 2  # only 2-1 and 2-5 are known from both sides

    def test_dead_relay_after_k_messages_never_hangs(self):
        seen_relay_death = False
        for k in range(0, 9):
            r = fig9(dead=[Fault(7, after_messages=k)])
            assert len(set(r.order)) == len(r.order)
            assert set(r.order) <= {0, *FIG9_IDS}
            assert r.complete == (not r.missing and not r.not_reached)  # 7 may die unseen
            assert r.link_time_s < 60.0
            if r.missing and 7 not in r.missing:
                seen_relay_death = True  # 7 sent its list, then stopped relaying for 3 and 9
                assert r.missing == [3, 9] and r.order == FIG9_ORDER
        assert seen_relay_death
        assert fig9(dead=[Fault(7, after_messages=100)]).complete

    @pytest.mark.parametrize("loss", [0.0, 0.3])
    def test_a_dead_module_on_the_way_is_given_up_at_link_speed(self, loss):
        """Module 7 dies having relayed nothing: module 2's requests to it go unacked, and 2
        answers UNREACHABLE, so the host gives 7 up after its link-level repeats (twice, with
        the end-to-end repeat), not after waiting out its end-to-end time-outs."""
        r = fig9(dead=[Fault(7, after_messages=1)], loss=loss)
        assert r.missing == [7] and r.stats.unreachable == 1 + mod.E2E_RETRIES
        net = Network(make_links(FIG9_PLAN, FIG9_HOST), FIG9_IDS)
        hop = transmit_time(frame_bytes(Frame(GetAdjList(0, 7, (), (3, 1))))) + net.timeout
        base = fig9(dead=[Fault(7, after_s=0.0)], loss=loss)  # 7 never answered a probe
        assert r.link_time_s <= base.link_time_s + (1 + mod.E2E_RETRIES) * (
            (1 + mod.MAX_RETRIES) * hop + 0.5)
        assert r.link_time_s < net.e2e_timeout(2)  # one time-out alone would take longer


class TestDifferences:
    """differences: the plan against what discovery found."""

    def test_differences_flipped_module(self):
        # module 9 docked belly-up: IR emitters meet, so the dock has no link
        flipped = plan(FIG9_IDS, FIG9_DOCKS, orientation={9: BELLY_UP})
        r = run_discovery(make_links(flipped, FIG9_HOST), FIG9_IDS)
        assert not r.complete and 9 not in r.order and r.not_reached == [9]
        assert differences(flipped, r.configuration(), host=2) == [
            "module 9 docked to module 7 port 4 is not seen (flipped module: IR emitters meet)",
            "module 9 of the plan is not discovered (flipped module: IR emitters meet)",
        ]
        # the same link missing while the plan says belly-down
        assert differences(FIG9_PLAN, r.configuration(), host=2)[0] == (
            "module 9 docked to module 7 port 4 is not seen "
            "(no IR link: flipped or misaligned module?)")

    def test_differences_spare_module(self):
        # spare module 12 held with its end face (port 3) aligned to module 3's free side port 2
        links = make_links(FIG9_PLAN, FIG9_HOST, extra=[((12, 3), (3, 2))])
        r = run_discovery(links, [*FIG9_IDS, 12])
        assert r.complete and r.order == [0, 2, 7, 3, 12, 9, 1, 5]
        assert differences(FIG9_PLAN, r.configuration()) == [
            "module 12 seen on module 3 port 2 but not docked in the plan (spare module?)",
            "module 12 is discovered but not in the plan",
        ]


def test_bad_input():
    links = make_links(FIG9_PLAN, FIG9_HOST)
    with pytest.raises(ValueError, match="unique"):
        run_discovery(links, [2, 2])
    with pytest.raises(TypeError, match="Fault"):  # a wrong type is a TypeError
        run_discovery(links, FIG9_IDS, dead=[7])
    with pytest.raises(TypeError, match="Configuration"):
        differences(FIG9_PLAN, {})


def test_long_snake_needs_no_deep_recursion():
    # AUXADJLIST recurses once per module along a snake; the search keeps its own stack
    ids = list(range(1, 201))
    snake = plan(ids, [(ids[k], ids[k + 1], 3) for k in range(len(ids) - 1)])
    links = make_links(snake, (ids[0], 3))
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(150)
    try:
        r = run_discovery(links, ids)
    finally:
        sys.setrecursionlimit(limit)
    assert r.complete and r.order == [0, *ids]


def repeats_on_the_air(result) -> tuple[int, int, int]:
    """Counted from the trace, apart from the counters: the GETID repeats into linked ports,
    the ARQ retransmissions (a data frame its sender puts on the air again) and the host's
    GETADJLIST repeats (its requests less the modules it asked)."""
    probes = link = requests = 0
    asked, last = set(), {}
    for e in result.trace:
        f = e.frame
        if isinstance(f.payload, GetId) and not f.payload.watch and not e.message:
            probes += e.receiver is not None
        if f.seq is not None and not isinstance(f.payload, Changed):
            link += last.get(e.sender) == f
            last[e.sender] = f
        if isinstance(f.payload, GetAdjList) and e.sender[0] == HOST_ID and e.message:
            requests += 1
            asked.add(f.payload.s_id)
    return probes, link, requests - len(asked)


class TestHonestReporting:
    """DiscoveryResult's reporting: complete, not reached, the cause of each difference, retries."""

    def test_no_host_cable_discovers_nothing_and_says_why(self):
        r = run_discovery(make_links(FIG9_PLAN, None), FIG9_IDS)
        assert not r.complete and r.order == [0] and r.not_reached == sorted(FIG9_IDS)
        lines = differences(FIG9_PLAN, r.configuration(), host=None)
        assert len(lines) == len(FIG9_DOCKS) + len(FIG9_IDS)
        assert all(line.endswith("(no host cable: nothing can be discovered)") for line in lines)

    @pytest.mark.parametrize("seed", range(3))
    def test_heavy_loss_on_the_host_cable_is_incomplete_not_flipped(self, seed):
        r = fig9(loss=0.9, seed=seed)
        assert not r.complete and r.not_reached
        lines = differences(FIG9_PLAN, r.configuration(), host=2, silent=r.missing)
        assert lines and not any("flipped" in line for line in lines)

    def test_a_dock_beyond_a_flipped_module_is_unreachable_not_flipped(self):
        ids = [1, 2, 3, 4, 5]
        snake = plan(ids, [(2, 1, 3), (3, 2, 3), (4, 3, 3), (5, 4, 3)], orientation={3: BELLY_UP})
        r = run_discovery(make_links(snake, (1, 2)), ids)
        assert not r.complete and r.order == [0, 1, 2] and r.not_reached == [3, 4, 5]
        assert differences(snake, r.configuration(), host=1) == [
            "module 3 docked to module 2 port 3 is not seen (flipped module: IR emitters meet)",
            "module 4 docked to module 3 port 3 is not seen (unreachable: behind an unlinked dock)",
            "module 5 docked to module 4 port 3 is not seen (unreachable: behind an unlinked dock)",
            "module 3 of the plan is not discovered (flipped module: IR emitters meet)",
            "module 4 of the plan is not discovered (unreachable: behind an unlinked dock)",
            "module 5 of the plan is not discovered (unreachable: behind an unlinked dock)",
        ]

    def test_a_silent_module_is_named_as_the_cause(self):
        r = fig9(dead={7: 0.5})
        lines = differences(FIG9_PLAN, r.configuration(), host=2, silent=r.missing)
        assert "module 3 of the plan is not discovered (behind module 7, which did not answer)" \
            in lines
        assert all("flipped" not in line for line in lines)

    def test_lossy_retries_are_counted_apart_from_probes(self):
        clean, lossy = fig9(), fig9(loss=0.3, seed=1)
        assert clean.retries == 0 and clean.probes > 0
        assert lossy.retries > 0
        s = lossy.stats
        assert lossy.retries == s.link_retries + s.probe_retries - s.idle_probe_retries \
            + s.e2e_retries
        assert lossy.probes == s.idle_probe_retries

    @pytest.mark.parametrize("loss, seed, max_retries", [
        (0.3, 1, mod.MAX_RETRIES), (0.5, 2, mod.MAX_RETRIES), (0.4, 0, 1), (0.4, 4, 1)])
    def test_retries_are_the_repeats_seen_on_the_air(self, loss, seed, max_retries):
        r = fig9(loss=loss, seed=seed, max_retries=max_retries, trace=True)
        s = r.stats
        probes, link, e2e = repeats_on_the_air(r)
        assert (s.probe_retries - s.idle_probe_retries, s.link_retries, s.e2e_retries) == \
            (probes, link, e2e)
        assert r.retries == s.retries == probes + link + e2e
        assert probes > 0 and link > 0 and (e2e > 0 or max_retries == mod.MAX_RETRIES)
        assert "retries" not in {f.name for f in dataclasses.fields(s)}  # derived, not stored


def test_a_configuration_holds_only_what_links_both_ends_report_join_to_the_cable():
    """Module 3 was listed through module 2, which still lists it, but 3's own list (asked
    for after its latch opened) is empty: the views disagree, and 3 is left out."""
    from conro_mj.sense.discovery import (
        DiscoveryResult,
        ListedModule,
        build_configuration_matrix,
        linked_ports,
    )

    modules = [ListedModule(0, 0, (), [1, None, None, None], (1, None, None, None)),
               ListedModule(1, 1, (1,), [0, None, 2, None], (0, None, 2, None)),
               ListedModule(2, 2, (1, 3), [1, None, None, 3], (1, None, None, 3)),
               ListedModule(3, 3, (1, 3, 4), [None] * 4, (None,) * 4)]
    notes = []
    links = linked_ports(modules, notes)
    c1 = build_configuration_matrix(modules, links)
    result = DiscoveryResult([0, 1, 2, 3], {m.id: list(m.ids) for m in modules}, c1,
                             c1[4:, 4:], 0, 0, 0, 0.0, True)
    config = result.configuration()
    assert sorted(config.modules) == [1, 2] and config.order == (1, 2)
    assert all({c.a, c.b} <= {1, 2} for c in config.connections)
    assert any("module 2 sees module 3" in n for n in notes)
