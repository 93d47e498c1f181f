"""Module firmware and the infrared network that carries its messages, on a simulated clock.

Each powered module runs a `ModuleFirmware` state machine; the host (ID 0) runs a
`HostFirmware` that executes a discovery program. A `Network` moves frames only across the
links of an `IRLinks` snapshot, one hop at a time, with the module's bit rate, per-hop
latency and an optional seeded loss. Time is event-driven link time in seconds, never the
wall clock, so a run is a pure function of (links, modules, loss, seed, faults).

Protocol (see module.py for the numbers):
- GETID() is a one-hop probe answered by ID(id) on the same port; the prober repeats it up to
  MAX_RETRIES times and records None for a port that never answers.
- GETADJLIST(m_id, s_id) is source-routed: it carries the ports still to take and records the
  ports it came in by, so the ADJLIST reply returns the same way. Each hop of a relayed
  message uses stop-and-wait ARQ (ack, timeout, at most MAX_RETRIES repeats). Per-hop ARQ,
  not end-to-end retries: over h hops an end-to-end exchange succeeds with (1-p)**(2h), which
  at p = 0.3 and h = 30 is 1e-9, while per hop it is (1-p)**2 = 0.49.
- The host repeats an unanswered GETADJLIST E2E_RETRIES times after a timeout bounded by the
  worst case of all hop retries, then gives up on that module: discovery never hangs.

Longer than 500 lines on purpose: the messages, their sizes, the counters, the node state
machines and the network are one protocol, each part read with the others, in that order.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque
from collections.abc import Callable, Generator, Iterable
from dataclasses import dataclass, replace

import numpy as np

from conro_mj.physics.ir import HOST_ID, HOST_PORT, IRLinks
from conro_mj.robot import module as mod

__all__ = [
    "MAX_ID", "Ack", "AdjList", "AskAdjList", "AskId", "Changed", "Fault", "Frame", "GetAdjList",
    "GetId", "HostCall", "HostFirmware", "HostProgram", "IdReply", "LinkEvent", "LinkStats",
    "Message", "ModuleFirmware", "Network", "PortList", "Unreachable", "frame_bytes",
    "transmit_time",
]

MAX_ID = mod.MAX_MODULE_ID

PortList = tuple[int | None, ...]


# --- Messages -----------------------------------------------------------------------------
@dataclass(frozen=True)
class GetId:
    """GETID(): asks the module on the far side of a port for its ID. `watch`: a topology
    watch probe (watch.py), a flag bit of the header (module.py), counted apart; it carries
    the prober's own ID (`origin`) and DOCKED flag (`docked`, a header bit), so the module
    that answers learns as much as its own probe of that port would tell it."""

    watch: bool = False
    origin: int | None = None
    docked: bool = False


@dataclass(frozen=True)
class IdReply:
    """ID(id): the answer to GETID(), sent back through the port it came in by.

    `docked`: "I answer through my active port (1) and its latch is closed"; `watch`: the
    answer to a watch probe. Both are flag bits of the frame header (module.py), so the frame
    is as long as without them."""

    id: int
    docked: bool = False
    watch: bool = False


@dataclass(frozen=True)
class GetAdjList:
    """GETADJLIST(m_id, s_id) on its way: `route` ports still to take, `back` ports come in by."""

    m_id: int
    s_id: int
    route: tuple[int, ...]
    back: tuple[int, ...] = ()


@dataclass(frozen=True)
class AdjList:
    """Module s_id's local adjacency list (IDs on ports 1..4) on its way back to m_id."""

    m_id: int
    s_id: int
    ports: PortList
    route: tuple[int, ...]


@dataclass(frozen=True)
class Unreachable:
    """UNREACHABLE(m_id, s_id): a relay could not pass a GETADJLIST for s_id on (its next
    link stayed silent through every repeat), sent back along the request's way in, so the
    host gives up on s_id at once instead of after its end-to-end time-out. Not in the paper
    (its modules do not fail); the paper's successors' adaptive protocol reports such
    failures."""

    m_id: int
    s_id: int
    route: tuple[int, ...]


@dataclass(frozen=True)
class Changed:
    """A topology watch's change report, relayed hop by hop through each module's up port
    to the host: module `origin`'s new docked view (IDs on ports 1..4) and the ports that
    went silent while docked (a dead or departed neighbour, not an opened latch)."""

    origin: int
    ports: PortList
    silent: tuple[int, ...] = ()


@dataclass(frozen=True)
class Ack:
    """Link-level acknowledgement of the data frame with sequence number `seq`."""

    seq: int


Message = GetId | IdReply | GetAdjList | AdjList | Unreachable | Changed | Ack


@dataclass(frozen=True)
class Frame:
    """What crosses one IR link: a message, with a sequence number when it is ARQ data."""

    payload: Message
    seq: int | None = None


def _route_bytes(route: tuple[int, ...]) -> int:
    return 1 + math.ceil(len(route) / mod.PORTS_PER_BYTE)


def frame_bytes(frame: Frame) -> int:
    """Size of a frame on the wire, from its fields (layout constants in module.py)."""
    p = frame.payload
    size = mod.FRAME_OVERHEAD_BYTES
    if isinstance(p, IdReply) or (isinstance(p, GetId) and p.origin is not None):
        size += mod.ID_BYTES
    elif isinstance(p, GetAdjList):
        size += 2 * mod.ID_BYTES + _route_bytes(p.route) + _route_bytes(p.back)
    elif isinstance(p, AdjList):
        size += 2 * mod.ID_BYTES + len(mod.PORTS) * mod.ID_BYTES + _route_bytes(p.route)
    elif isinstance(p, Unreachable):
        size += 2 * mod.ID_BYTES + _route_bytes(p.route)
    elif isinstance(p, Changed):
        size += mod.ID_BYTES + len(mod.PORTS) * mod.ID_BYTES + mod.SILENT_MASK_BYTES
    return size


def transmit_time(nbytes: int) -> float:
    """Seconds a frame of `nbytes` occupies a transmitter (serial bit rate, bits per byte)."""
    return nbytes * mod.IR_BITS_PER_BYTE / mod.IR_BIT_RATE


# The frames whose size does not depend on their fields (the watch's hot path), by type.
_FIXED_AIRTIME = {kind: transmit_time(frame_bytes(Frame(example))) for kind, example in
                  ((IdReply, IdReply(0)), (Ack, Ack(0)))}
# GETID's two sizes: plain (False) and a watch probe carrying its origin (True)
_GETID_AIRTIME = {False: transmit_time(frame_bytes(Frame(GetId()))),
                  True: transmit_time(frame_bytes(Frame(GetId(True, origin=1))))}


# --- Counters and faults --------------------------------------------------------------------
@dataclass
class LinkStats:
    """Everything the network did. `retries` counts the repeats after a lost frame or a
    silent neighbour; the GETID repeats into free ports (no IR link: nothing can answer, it is
    how a port is found free) are counted apart, as `idle_probe_retries` (the "probes")."""

    messages: int = 0  # messages originated: GETID, ID, GETADJLIST (incl. repeats), ADJLIST
    hops: int = 0  # first transmissions of a message over one link (relaying adds hops)
    link_retries: int = 0  # ARQ retransmissions of a relayed frame
    probe_retries: int = 0  # GETID repeats
    idle_probe_retries: int = 0  # the GETID repeats into ports with no IR link (free ports)
    e2e_retries: int = 0  # GETADJLIST repeats by the host
    acks: int = 0
    frames: int = 0  # every frame put on the air: hops + link/probe retries + acks
    lost: int = 0  # frames the loss model dropped
    dropped: int = 0  # messages a sender gave up on after MAX_RETRIES
    unreachable: int = 0  # UNREACHABLE replies sent by relays (a request's next link is dead)
    misrouted: int = 0  # requests that reached the end of their route at the wrong module
    # topology watch (watch.py), apart from the counters above; frames/acks/lost include it
    watch_messages: int = 0  # watch GETIDs (incl. repeats) and their ID answers
    reports: int = 0  # Changed reports originated
    report_hops: int = 0  # first transmissions of a Changed over one link (relaying adds)
    report_retries: int = 0  # ARQ retransmissions of a Changed
    reports_unroutable: int = 0  # Changed a module could not send on: no up port learnt yet

    @property
    def retries(self) -> int:
        """The repeats after a lost frame or a silent neighbour: link_retries + the GETID
        repeats into linked ports (probe_retries - idle_probe_retries) + e2e_retries.
        Derived, so it is not a field (not in `vars()` or `dataclasses.fields`)."""
        return self.link_retries + self.probe_retries - self.idle_probe_retries + self.e2e_retries


@dataclass(frozen=True)
class Fault:
    """Module `module_id` stops answering at link time `after_s` or after `after_messages`."""

    module_id: int
    after_s: float | None = None
    after_messages: int | None = None

    def __post_init__(self):
        if self.after_s is None and self.after_messages is None:
            raise ValueError(f"fault of module {self.module_id}: give after_s or after_messages")
        if self.after_s is not None and not self.after_s >= 0:
            raise ValueError(f"fault of module {self.module_id}: after_s must be >= 0")
        if self.after_messages is not None and self.after_messages < 0:
            raise ValueError(f"fault of module {self.module_id}: after_messages must be >= 0")


@dataclass(frozen=True)
class LinkEvent:
    """One frame on the air, for recording: when, from where, to where, what, and if lost.

    `message` marks the frame that puts a message counted in `LinkStats.messages` on the air
    (so their number equals it); `frame` is the frame itself (payload fields for display)."""

    start: float
    end: float
    sender: tuple[int, int]
    receiver: tuple[int, int] | None
    kind: str
    lost: bool
    message: bool = False
    frame: Frame | None = None


# --- Host program calls ---------------------------------------------------------------------
@dataclass(frozen=True)
class AskId:
    """Host program call: GETID() through the host's cable; result: an ID or None."""


@dataclass(frozen=True)
class AskAdjList:
    """Host program call: GETADJLIST(0, s_id) along `route`; result: 4 IDs/None, or None."""

    s_id: int
    route: tuple[int, ...]


HostCall = AskId | AskAdjList
HostProgram = Generator[HostCall, object, object]


# --- Firmware -------------------------------------------------------------------------------
class _ArqSender:
    """Stop-and-wait sender of one port: one frame in flight, acked or repeated, then the next."""

    def __init__(self, node: _Node, port: int):
        self.node, self.port = node, port
        self.queue: deque[tuple[Message, bool]] = deque()  # (message, counted in messages)
        self.seq = 0
        self.in_flight: Frame | None = None
        self.counted = False
        self.attempts = 0
        self.token = 0

    def send(self, message: Message, counted: bool = False) -> None:
        """Queue `message`; `counted` when it is a new message (not a relay) for the trace."""
        self.queue.append((message, counted))
        if self.in_flight is None:
            self._next()

    def _next(self) -> None:
        if not self.queue:
            self.in_flight = None
            return
        self.seq = (self.seq + 1) % 256
        message, self.counted = self.queue.popleft()
        self.in_flight = Frame(message, self.seq)
        self.attempts = 0
        self._transmit()

    def _transmit(self) -> None:
        net = self.node.net
        if isinstance(self.in_flight.payload, Changed):
            if self.attempts == 0:
                net.stats.report_hops += 1
            else:
                net.stats.report_retries += 1
        elif self.attempts == 0:
            net.stats.hops += 1
        else:
            net.stats.link_retries += 1
        self.attempts += 1
        self.token += 1
        end = net.transmit(self.node.id, self.port, self.in_flight,
                           message=self.counted and self.attempts == 1)
        token = self.token
        net.at(end + net.timeout, self.node.id, lambda: self._timeout(token))

    def _timeout(self, token: int) -> None:
        if token != self.token or self.in_flight is None:
            return
        if self.attempts <= self.node.net.max_retries:
            self._transmit()
        else:
            self.node.net.stats.dropped += 1
            message = self.in_flight.payload
            self._next()
            self.node.dropped(self.port, message)

    def on_ack(self, seq: int) -> None:
        """The far end acknowledged frame `seq`: if it is the one in flight, stop its timer
        and send the next queued message (a stale or duplicate ack changes nothing)."""
        if self.in_flight is not None and self.in_flight.seq == seq:
            self.token += 1
            self._next()


class _Node:
    """What the host and the modules share: ports, ARQ, duplicate filter and GETID probes."""

    ports: tuple[int, ...] = mod.PORTS

    def __init__(self, node_id: int, net: Network):
        self.id, self.net = node_id, net
        self.senders = {p: _ArqSender(self, p) for p in self.ports}
        self.last_seq: dict[int, int] = {}
        self.local: dict[int, int | None] = {}  # port -> ID seen there, once probed
        self.docked_reply: dict[int, bool] = {}  # port -> the answer there came docked=True
        self._probe_token: dict[int, int] = {}
        self._probe_attempts: dict[int, int] = {}

    # receiving
    def on_frame(self, port: int, frame: Frame) -> None:
        """A frame arrived on `port`: ack and de-duplicate data, then handle the message."""
        if isinstance(frame.payload, Ack):
            self.senders[port].on_ack(frame.payload.seq)
            return
        if frame.seq is not None:
            self.net.send_raw(self.id, port, Ack(frame.seq), ack=True)
            if self.last_seq.get(port) == frame.seq:
                return
            self.last_seq[port] = frame.seq
        self.net.count_handled(self.id)
        self.handle(port, frame.payload)

    def dropped(self, port: int, message: Message) -> None:
        """The sender of `port` gave `message` up (no ack through every repeat)."""

    def handle(self, port: int, message: Message) -> None:
        """Act on a message that came in on `port` (acked and de-duplicated already): answer
        a GETID with ID on the same port, take an ID as the answer to this node's probe (or
        to a watch probe). Subclasses handle their own messages and pass the rest here."""
        if isinstance(message, GetId):
            self.net.send_raw(self.id, port, IdReply(self.id, self.answers_docked(port),
                                                     message.watch), watch=message.watch)
        elif isinstance(message, IdReply):
            if message.watch:
                self.watch_answered(port, message)
            else:
                self.docked_reply[port] = message.docked
                self._probe_answered(port, message.id)

    def answers_docked(self, port: int) -> bool:
        """The docked flag of an ID answer through `port`: the host's cable has no latch."""
        return False

    def watch_answered(self, port: int, reply: IdReply) -> None:
        """The answer to a topology-watch probe (watch.py); plain firmware sends none."""

    # GETID probes
    def probe(self, port: int) -> None:
        """Send GETID() through `port`, repeating until an ID comes back or retries run out."""
        self._probe_attempts[port] = 0
        self._probe_send(port)

    def _probe_send(self, port: int) -> None:
        net = self.net
        attempt = self._probe_attempts[port]
        if attempt:
            net.stats.probe_retries += 1  # into a free port also idle_probe_retries (transmit)
        self._probe_attempts[port] = attempt + 1
        token = self._probe_token.get(port, 0) + 1
        self._probe_token[port] = token
        end = net.send_raw(self.id, port, GetId(), repeat=attempt > 0)
        net.at(end + net.timeout, self.id, lambda: self._probe_timeout(port, token))

    def _probe_timeout(self, port: int, token: int) -> None:
        if self._probe_token.get(port) != token or port in self.local:
            return
        if self._probe_attempts[port] <= self.net.max_retries:
            self._probe_send(port)
        else:
            self._probe_done(port, None)

    def _probe_answered(self, port: int, node_id: int) -> None:
        if port in self._probe_attempts and port not in self.local:
            self._probe_token[port] = self._probe_token.get(port, 0) + 1
            self._probe_done(port, node_id)

    def _probe_done(self, port: int, node_id: int | None) -> None:
        self.local[port] = node_id

    def local_list(self) -> PortList:
        """The local adjacency list, ports 1..4 (None where nothing answered)."""
        return tuple(self.local.get(p) for p in mod.PORTS)


class ModuleFirmware(_Node):
    """A Conro module: probes its ports on power-up, answers GETID, relays/answers GETADJLIST."""

    def __init__(self, node_id: int, net: Network):
        super().__init__(node_id, net)
        self._waiting: list[GetAdjList] = []  # requests that came before the probes finished

    @property
    def ready(self) -> bool:
        """True once every port has been probed."""
        return len(self.local) == len(self.ports)

    def power_up(self) -> None:
        """The module gets power: probe every port with GETID (`probe`); GETADJLIST requests
        that arrive before the last probe is done wait for it."""
        for port in self.ports:
            self.probe(port)

    def latched(self) -> bool:
        """The latch sensor of the module's own active connector (Network.set_latched)."""
        return self.net.latched is not None and self.id in self.net.latched

    def answers_docked(self, port: int) -> bool:
        return port == mod.ACTIVE_PORT and self.latched()

    def docked_view(self) -> PortList:
        """IDs on ports 1..4 that are docks: port 1 when linked and its own latch is closed,
        a passive port when the answer on it came with docked=True; the host's cable always.
        Stray IR links (two passive faces, an open active face passing a face) are left out."""
        out = []
        for p in mod.PORTS:
            i = self.local.get(p)
            if i is not None and i != HOST_ID:
                counts = self.latched() if p == mod.ACTIVE_PORT else self.docked_reply.get(p)
                i = i if counts else None
            out.append(i)
        return tuple(out)

    def local_list(self) -> PortList:
        """What the module answers GETADJLIST with: its docked view once the network has
        latch information (Network.set_latched), else every port that answered."""
        if self.net.latched is None:
            return super().local_list()
        return self.docked_view()

    def handle(self, port: int, message: Message) -> None:
        """A GETADJLIST is relayed along its route (recording `port` as the way back) or,
        at its end, answered with this module's list; an ADJLIST is relayed along the ports
        it came by, back to the host. Anything else as every node does (GETID, ID)."""
        if isinstance(message, GetAdjList):
            self._on_request(GetAdjList(message.m_id, message.s_id, message.route,
                                        message.back + (port,)))
        elif isinstance(message, AdjList | Unreachable):
            self._relay_reply(message)
        else:
            super().handle(port, message)

    def _on_request(self, req: GetAdjList) -> None:
        if req.route:
            self._send(req.route[0], GetAdjList(req.m_id, req.s_id, req.route[1:], req.back))
        elif req.s_id != self.id:
            self.net.stats.misrouted += 1
        elif self.ready:
            self._answer(req)
        else:
            self._waiting.append(req)

    def _answer(self, req: GetAdjList) -> None:
        back = tuple(reversed(req.back))
        self.net.stats.messages += 1
        self.senders[back[0]].send(AdjList(req.m_id, self.id, self.local_list(), back[1:]),
                                   counted=True)

    def dropped(self, port: int, message: Message) -> None:
        """A GETADJLIST this module relayed found its next link dead: say so to the host,
        back the way the request came (a reply that cannot go on just ends here)."""
        if isinstance(message, GetAdjList) and message.back:
            back = tuple(reversed(message.back))
            self.net.stats.messages += 1
            self.net.stats.unreachable += 1
            self.senders[back[0]].send(Unreachable(message.m_id, message.s_id, back[1:]),
                                       counted=True)

    def _relay_reply(self, reply: AdjList | Unreachable) -> None:
        if reply.route:
            self._send(reply.route[0], replace(reply, route=reply.route[1:]))
        else:
            self.net.stats.misrouted += 1

    def _send(self, port: int, message: Message) -> None:
        if port not in self.senders:
            self.net.stats.misrouted += 1
            return
        self.senders[port].send(message)

    def _probe_done(self, port: int, node_id: int | None) -> None:
        super()._probe_done(port, node_id)
        if self.ready:
            waiting, self._waiting = self._waiting, []
            for req in waiting:
                self._answer(req)


class HostFirmware(_Node):
    """The host computer (ID 0), one cable on its port 1; runs a discovery program."""

    ports = (HOST_PORT,)

    def __init__(self, net: Network):
        super().__init__(HOST_ID, net)
        self.program: HostProgram | None = None
        self.result: object = None
        self.done = False
        self._call: HostCall | None = None
        self._e2e_token = 0
        self._e2e_attempts = 0

    def start(self, program: HostProgram) -> None:
        """Run `program` from now (again, once the previous one has ended).

        The program is a generator that yields `AskId` / `AskAdjList` calls and gets each
        call's result sent back (an ID or None; four IDs/None or None); its return value
        becomes `result`, and `done` turns True.

        Raises:
            TypeError: the program yields something else (raised when it does).
        """
        self.program, self.result, self.done = program, None, False
        self._resume(None)

    def _resume(self, value: object) -> None:
        try:
            call = self.program.send(value)
        except StopIteration as stop:
            self.result, self.done, self._call = stop.value, True, None
            return
        self._call = call
        if isinstance(call, AskId):
            self.local.pop(HOST_PORT, None)
            self.probe(HOST_PORT)
        elif isinstance(call, AskAdjList):
            self._e2e_attempts = 0
            self._request()
        else:
            raise TypeError(f"host program yielded {call!r}: expected AskId or AskAdjList")

    def _probe_done(self, port: int, node_id: int | None) -> None:
        super()._probe_done(port, node_id)
        if isinstance(self._call, AskId):
            self._resume(node_id)

    def _request(self) -> None:
        call = self._call
        net = self.net
        if self._e2e_attempts:
            net.stats.e2e_retries += 1
        self._e2e_attempts += 1
        net.stats.messages += 1
        self.senders[HOST_PORT].send(GetAdjList(self.id, call.s_id, call.route[1:]), counted=True)
        self._e2e_token += 1
        token = self._e2e_token
        net.at(net.now + net.e2e_timeout(len(call.route)), self.id,
               lambda: self._request_timeout(token))

    def dropped(self, port: int, message: Message) -> None:
        """The cable's far end did not take the current GETADJLIST: as an UNREACHABLE."""
        call = self._call
        if (isinstance(message, GetAdjList) and isinstance(call, AskAdjList)
                and message.s_id == call.s_id):
            self._unreachable()

    def _unreachable(self, retry: bool = True) -> None:
        """The way to the current call's module is dead: repeat the request now (a relay may
        have lost every repeat by chance), or give that module up."""
        self._e2e_token += 1
        if retry and self._e2e_attempts <= mod.E2E_RETRIES:
            self._request()
        else:
            self._resume(None)

    def _request_timeout(self, token: int) -> None:
        if token != self._e2e_token or not isinstance(self._call, AskAdjList):
            return
        if self._e2e_attempts <= mod.E2E_RETRIES:
            self._request()
        else:
            self._e2e_token += 1
            self._resume(None)

    def handle(self, port: int, message: Message) -> None:
        """The ADJLIST the current `AskAdjList` waits for resumes the program; a GETADJLIST
        reaching the host is misrouted. Anything else as every node does."""
        call = self._call
        mine = (isinstance(call, AskAdjList) and isinstance(message, AdjList | Unreachable)
                and message.s_id == call.s_id and message.m_id == self.id
                and not message.route)
        if isinstance(message, AdjList):
            if mine:
                self._e2e_token += 1
                self._resume(tuple(message.ports))
        elif isinstance(message, Unreachable):
            if mine:
                self._unreachable()
        elif isinstance(message, GetAdjList):
            self.net.stats.misrouted += 1
        else:
            super().handle(port, message)


_PORT_SET = frozenset(mod.PORTS)


# --- Network ----------------------------------------------------------------------------------
def _check_links(links: IRLinks) -> None:
    """ValueError naming the first bad link: ends not (id, port), a port out of range, a
    link not symmetric or to itself. Checked at every snapshot, so the common case (all
    well formed) is one pass; the loop below only finds the culprit."""
    peer = links.peer
    try:
        if (all(peer.get(far) == end and far != end for end, far in peer.items())
                and {p for m, p in peer if m != HOST_ID} <= _PORT_SET
                and {p for m, p in peer if m == HOST_ID} <= {HOST_PORT}):
            return
    except (TypeError, ValueError):  # an end that is not a hashable (id, port) pair
        pass
    for (m, p), far in links.peer.items():
        if not (isinstance(far, tuple) and len(far) == 2):
            raise ValueError(f"IR link of module {m} port {p}: far end {far!r} is not (id, port)")
        if (m == HOST_ID and p != HOST_PORT) or (far[0] == HOST_ID and far[1] != HOST_PORT):
            raise ValueError(f"IR link {(m, p)} <-> {far}: the host has only port {HOST_PORT}")
        for mm, pp in ((m, p), far):
            if mm != HOST_ID and pp not in mod.PORTS:
                raise ValueError(f"IR link {(m, p)} <-> {far}: port {pp} is not one of 1..4")
        if links.peer.get(far) != (m, p):
            raise ValueError(f"IR link {(m, p)} -> {far} is not symmetric")
        if far == (m, p):
            raise ValueError(f"IR link of module {m} port {p} leads to itself")


def check_module_ids(module_ids: Iterable[int]) -> list[int]:
    """The powered modules' IDs as a list; TypeError if one is not an integer, ValueError if
    one is not a unique ID in 1..MAX_ID."""
    ids = list(module_ids)
    for i in ids:
        if isinstance(i, bool) or not isinstance(i, int | np.integer):
            raise TypeError(f"module id {i!r} is not an integer")
        if not 1 <= i <= MAX_ID:
            raise ValueError(f"module id {i} out of range 1..{MAX_ID} (0 is the host)")
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise ValueError(f"module ids must be unique, repeated: {dup}")
    return [int(i) for i in ids]


# A scheduled event: (time, order, owner, action). A plain tuple, so the heap compares
# in C; `order` (a counter) is unique, so ties in time keep the order of scheduling and
# the action itself is never compared.
_Event = tuple[float, int, int, Callable[[], None]]


class Network:
    """The IR network: powered modules' firmware, the host, links, loss and the event clock.

    Steppable, so a physics loop can drive it: `advance(until)` runs every event up to
    `until`; `set_links`, `set_latched` and `kill` change the world from `now` on. `run`
    runs one host program to its end on a fixed snapshot (what discovery alone uses)."""

    module_class: type[ModuleFirmware] = ModuleFirmware
    host_class: type[HostFirmware] = HostFirmware

    def __init__(self, links: IRLinks, module_ids: Iterable[int], loss: float = 0.0,
                 seed: int = 0, faults: Iterable[Fault] = (), *,
                 max_retries: int = mod.MAX_RETRIES, timeout: float = mod.MESSAGE_TIMEOUT,
                 trace: bool = False):
        if not isinstance(links, IRLinks):
            raise TypeError(f"links must be IRLinks, got {type(links).__name__}")
        _check_links(links)
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss rate {loss} must be in [0, 1)")
        if max_retries < 0:
            raise ValueError(f"max_retries {max_retries} must be >= 0")
        if not timeout > 0:
            raise ValueError(f"timeout {timeout} must be > 0")
        ids = check_module_ids(module_ids)
        self.links, self.loss = links, float(loss)
        self.max_retries, self.timeout = int(max_retries), float(timeout)
        self.rng = np.random.default_rng(seed)
        self.stats = LinkStats()
        self.trace: list[LinkEvent] | None = [] if trace else None
        self.now = 0.0
        self._events: list[_Event] = []
        self._order = itertools.count()
        self._busy: dict[tuple[int, int], float] = {}
        self.faults: dict[int, Fault] = {}
        for f in faults:
            if f.module_id not in ids:
                raise ValueError(f"fault names module {f.module_id}, which is not powered")
            self.faults[f.module_id] = f
        self.handled: dict[int, int] = dict.fromkeys(ids, 0)
        self.latched: frozenset[int] | None = None  # None: no latch information, all links
        self._powered = False
        self.host = self.host_class(self)
        self.modules = {i: self.module_class(i, self) for i in ids}
        self.nodes: dict[int, _Node] = {HOST_ID: self.host, **self.modules}

    # clock
    def at(self, time: float, owner: int, action: Callable[[], None]) -> None:
        """Run `action` at link time `time`, unless node `owner` is dead by then."""
        heapq.heappush(self._events, (time, next(self._order), owner, action))

    def alive(self, node_id: int) -> bool:
        """False once a node's fault has struck (the host never fails)."""
        f = self.faults.get(node_id)
        if f is None:
            return True
        if f.after_s is not None and self.now >= f.after_s:
            return False
        return f.after_messages is None or self.handled[node_id] < f.after_messages

    def count_handled(self, node_id: int) -> None:
        """One more message handled by module `node_id` (for `Fault.after_messages`)."""
        if node_id in self.handled:
            self.handled[node_id] += 1

    # links
    def send_raw(self, sender: int, port: int, message: Message, *, ack: bool = False,
                 repeat: bool = False, watch: bool = False) -> float:
        """Put an unacknowledged frame (GETID, ID, ack) on the air; returns its end time.
        `watch`: a topology-watch frame, counted in `watch_messages` only."""
        counted = not ack and not repeat and not watch
        if ack:
            self.stats.acks += 1
        elif watch:
            self.stats.watch_messages += 1
        elif counted:
            self.stats.messages += 1
            self.stats.hops += 1
        return self.transmit(sender, port, Frame(message), message=counted)

    def transmit(self, sender: int, port: int, frame: Frame, message: bool = False) -> float:
        """Send one frame through `port`: serialised on the port's transmitter, maybe lost,
        delivered to whatever the IR link joins it to. Returns when the frame has left.
        `message`: this frame originates a counted message (kept in the trace)."""
        key = (sender, port)
        start = max(self.now, self._busy.get(key, 0.0))
        payload = type(frame.payload)
        if payload is GetId:
            airtime = _GETID_AIRTIME[frame.payload.origin is not None]
        else:
            airtime = _FIXED_AIRTIME.get(payload)
        end = start + (transmit_time(frame_bytes(frame)) if airtime is None else airtime)
        self._busy[key] = end
        self.stats.frames += 1
        far = self.links.peer.get(key)
        if (far is None and isinstance(frame.payload, GetId) and not message
                and not frame.payload.watch):
            self.stats.idle_probe_retries += 1  # a repeated probe into a port with no link
        lost = far is not None and self.loss > 0 and self.rng.random() < self.loss
        if lost:
            self.stats.lost += 1
        elif far is not None:
            node = self.nodes.get(far[0])
            if node is not None:
                self.at(end + mod.HOP_LATENCY, far[0], lambda: node.on_frame(far[1], frame))
        if self.trace is not None:
            kind = type(frame.payload).__name__
            self.trace.append(LinkEvent(start, end, (sender, port), far, kind, lost, message,
                                        frame))
        return end

    def e2e_timeout(self, hops: int) -> float:
        """How long the host waits for an ADJLIST over `hops` links: every hop of request and
        reply using all its retries, after the slowest possible power-up probing."""
        probe = (self.max_retries + 1) * (transmit_time(frame_bytes(Frame(GetId())))
                                          + self.timeout)
        route = (HOST_PORT,) * hops
        req = frame_bytes(Frame(GetAdjList(0, 0, route, route)))
        rep = frame_bytes(Frame(AdjList(0, 0, (None,) * 4, route)))
        ack = transmit_time(frame_bytes(Frame(Ack(0))))
        per_hop = sum((self.max_retries + 1) * (transmit_time(n) + ack + self.timeout)
                      + mod.HOP_LATENCY for n in (req, rep))
        return probe + hops * per_hop + self.timeout

    # the world changing (called by whoever owns the physics)
    def set_links(self, links: IRLinks) -> None:
        """Replace the IR snapshot from `now` on; frames already on their way still arrive."""
        if not isinstance(links, IRLinks):
            raise TypeError(f"links must be IRLinks, got {type(links).__name__}")
        _check_links(links)
        self.links = links

    def set_latched(self, ids: Iterable[int]) -> None:
        """The modules whose active latch (port 1) is closed, from `now` on. Once called,
        modules answer GETADJLIST from their docked view (ModuleFirmware.docked_view)."""
        self.latched = frozenset(int(i) for i in ids)

    def kill(self, module_id: int, at: float) -> None:
        """Module `module_id` loses power at link time `at` (>= now): its firmware falls
        silent (a Fault; an earlier fault of the same module stays)."""
        if module_id not in self.modules:
            raise ValueError(f"kill names module {module_id}, which is not powered")
        if not at >= self.now:
            raise ValueError(f"kill of module {module_id} at {at} s: the network is at "
                             f"{self.now} s")
        old = self.faults.get(module_id)
        if old is None or old.after_s is None or old.after_s > at:
            self.faults[module_id] = Fault(module_id, after_s=float(at),
                                           after_messages=None if old is None
                                           else old.after_messages)

    # running
    def power_up(self) -> None:
        """Power every module up now (once): each probes its ports."""
        if self._powered:
            return
        self._powered = True
        for node in self.modules.values():
            self.at(self.now, node.id, node.power_up)

    def _step(self) -> None:
        self.now, _, owner, action = heapq.heappop(self._events)
        if self.alive(owner):
            action()

    def advance(self, until: float) -> None:
        """Process every event with time <= `until`, then leave `now == until`. Powers the
        modules up on the first call."""
        if not until >= self.now:
            raise ValueError(f"advance to {until} s: the network is already at {self.now} s")
        self.power_up()
        while self._events and self._events[0][0] <= until:
            self._step()
        self.now = float(until)

    def run(self, program: HostProgram, max_time: float | None = None) -> object:
        """Power up every module, run the host's program to its end; returns its value.

        Stops at the program's end (link time `now`), or when nothing is left to happen or
        `max_time` passes (then the host's `done` is False)."""
        self.power_up()
        self.host.done = False
        self.at(self.now, HOST_ID, lambda: self.host.start(program))
        while self._events and not self.host.done:
            if max_time is not None and self._events[0][0] > max_time:
                self.now = max_time
                break
            self._step()
        return self.host.result
