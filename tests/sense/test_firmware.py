"""The message layer on hand-made IR links: frame sizes, timing, probes, relays, loss, faults."""

from __future__ import annotations

import pytest

from conro_mj.physics.ir import IRLinks
from conro_mj.robot import module as mod
from conro_mj.sense.firmware import (
    AdjList,
    AskAdjList,
    AskId,
    Fault,
    Frame,
    GetAdjList,
    GetId,
    IdReply,
    Network,
    frame_bytes,
    transmit_time,
)


def links(*pairs) -> IRLinks:
    """Symmetric IRLinks from ((module, port), (module, port)) pairs."""
    peer = {}
    for a, b in pairs:
        peer[a] = b
        peer[b] = a
    return IRLinks(peer)


# host - 5(port 3); 5.1 -> 6.3; 6.1 -> 7.2: a chain of three, host at the passive end
CHAIN = links(((0, 1), (5, 3)), ((5, 1), (6, 3)), ((6, 1), (7, 2)))


def ask(*calls):
    """A host program that makes `calls` in turn and returns their results."""
    results = []
    for call in calls:
        results.append((yield call))
    return results


def test_frame_sizes_follow_the_fields():
    o, i = mod.FRAME_OVERHEAD_BYTES, mod.ID_BYTES
    assert frame_bytes(Frame(GetId())) == o
    assert frame_bytes(Frame(IdReply(9))) == o + i
    # route of 5 ports packs into 2 bytes behind its length byte; empty back route: 1 byte
    assert frame_bytes(Frame(GetAdjList(0, 9, (1, 2, 3, 4, 1)), seq=1)) == o + 2 * i + 3 + 1
    assert frame_bytes(Frame(AdjList(0, 9, (1, None, 2, None), (3,)), 1)) == o + 6 * i + 2
    assert transmit_time(12) == pytest.approx(12 * mod.IR_BITS_PER_BYTE / mod.IR_BIT_RATE)


def test_getid_exchange_takes_the_exact_link_time():
    net = Network(links(((0, 1), (5, 3))), [5])
    assert net.run(ask(AskId())) == [5]
    # host's GETID (4 bytes) + latency; module 5's own GETID probe holds its transmitter for
    # 4 bytes, then its 6-byte reply follows at once, + latency
    expected = transmit_time(4) + mod.HOP_LATENCY + transmit_time(6) + mod.HOP_LATENCY
    assert net.now == pytest.approx(expected)


def test_power_up_gives_local_adjacency_lists():
    net = Network(CHAIN, [5, 6, 7])
    lists = net.run(ask(AskId(), AskAdjList(5, (1,)), AskAdjList(6, (1, 1)),
                        AskAdjList(7, (1, 1, 1))))
    assert lists == [5, (6, None, 0, None), (7, None, 5, None), (None, 6, None, None)]
    assert net.modules[7].local_list() == (None, 6, None, None)


def test_relay_follows_the_route_and_counts_hops():
    net = Network(CHAIN, [5, 6, 7])
    net.run(ask(AskId(), AskAdjList(7, (1, 1, 1))))
    # probes: 12 module ports + host; an ID reply from each of the 6 linked port ends
    probes, replies = 13, 6
    assert net.stats.messages == probes + replies + 2
    assert net.stats.hops == probes + replies + 3 + 3
    assert net.stats.acks == 6
    assert net.stats.link_retries == net.stats.e2e_retries == net.stats.dropped == 0


def test_wrong_route_is_not_short_cut_and_times_out():
    net = Network(CHAIN, [5, 6, 7])
    # a route that ends at module 6 while asking for 7: 6 refuses, host gives up, bounded
    assert net.run(ask(AskAdjList(7, (1, 1)))) == [None]
    assert net.stats.misrouted == 1 + mod.E2E_RETRIES
    assert net.stats.e2e_retries == mod.E2E_RETRIES
    assert net.now <= (mod.E2E_RETRIES + 1) * net.e2e_timeout(2) + 1e-9


def test_free_ports_are_probed_a_bounded_number_of_times():
    net = Network(links(((0, 1), (5, 3))), [5], max_retries=3)
    net.run(ask(AskAdjList(5, (1,))))
    assert net.modules[5].local_list() == (None, None, 0, None)
    assert net.stats.idle_probe_retries == net.stats.probe_retries == 3 * 3
    assert net.stats.retries == 0  # probes of free ports are not retries


def test_unpowered_module_never_answers():
    net = Network(links(((0, 1), (5, 3))), [])
    assert net.run(ask(AskId())) == [None]
    assert net.stats.probe_retries == mod.MAX_RETRIES
    assert net.stats.idle_probe_retries == 0  # the link is there, nobody answers


def test_loss_is_seeded_and_retried():
    def counts(seed):
        net = Network(CHAIN, [5, 6, 7], loss=0.3, seed=seed)
        out = net.run(ask(AskId(), AskAdjList(7, (1, 1, 1))))
        return out, net.stats, net.now

    a, b, c = counts(3), counts(3), counts(4)
    assert a == b
    assert a[0] == [5, (None, 6, None, None)]
    assert a[1].lost > 0 and a[1].link_retries > 0
    assert (a[1], a[2]) != (c[1], c[2])


def test_dead_module_stops_answering():
    # 6 dead from the start: 5 sees nothing on port 1, and 7 is cut off
    net = Network(CHAIN, [5, 6, 7], faults=[Fault(6, after_messages=0)])
    out = net.run(ask(AskAdjList(5, (1,)), AskAdjList(6, (1, 1))))
    assert out == [(None, None, 0, None), None]
    # dead after its 4 power-up messages (2 GETIDs, 2 IDs): 5 saw it, it no longer relays
    net = Network(CHAIN, [5, 6, 7], faults=[Fault(6, after_messages=4)])
    out = net.run(ask(AskAdjList(5, (1,)), AskAdjList(7, (1, 1, 1))))
    assert out == [(6, None, 0, None), None]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(loss=1.0), "loss rate"),
        (dict(loss=-0.1), "loss rate"),
        (dict(module_ids=[5, 5]), "unique"),
        (dict(module_ids=[0]), "out of range"),
        (dict(faults=[Fault(9, after_s=1.0)]), "not powered"),
        (dict(max_retries=-1), "max_retries"),
        (dict(links=IRLinks({(5, 1): (6, 3)})), "not symmetric"),
        (dict(links=links(((0, 2), (5, 3)))), "only port 1"),
        (dict(links=links(((5, 7), (6, 3)))), "not one of 1..4"),
    ],
)
def test_bad_input_raises_value_error(kwargs, message):
    args = dict(links=CHAIN, module_ids=[5, 6, 7]) | kwargs
    links_, ids = args.pop("links"), args.pop("module_ids")
    with pytest.raises(ValueError, match=message):
        Network(links_, ids, **args)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(module_ids=["a"]), "not an integer"),
        (dict(module_ids=[True]), "not an integer"),
        (dict(links={(5, 1): (6, 3), (6, 3): (5, 1)}), "must be IRLinks, got dict"),
    ],
)
def test_wrong_type_raises_type_error(kwargs, message):
    args = dict(links=CHAIN, module_ids=[5, 6, 7]) | kwargs
    links_, ids = args.pop("links"), args.pop("module_ids")
    with pytest.raises(TypeError, match=message):
        Network(links_, ids, **args)


def test_set_links_and_host_program_check_types():
    net = Network(CHAIN, [5, 6, 7])
    with pytest.raises(TypeError, match="must be IRLinks"):
        net.set_links({})

    def bad_program():
        yield "GETID"

    with pytest.raises(TypeError, match="expected AskId or AskAdjList"):
        net.run(bad_program())


def test_fault_needs_a_trigger():
    with pytest.raises(ValueError, match="after_s or after_messages"):
        Fault(5)
