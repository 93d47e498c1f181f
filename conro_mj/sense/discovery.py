"""Configuration discovery as the paper's Sec. 4: BUILDADJLIST, AUXADJLIST and
BUILDCONFIGURATIONMATRIX.

The host learns the robot only from the answers to GETID() and GETADJLIST() that the
firmware network (firmware.py) carries over the IR links. A module's index is its position in
the list (the paper's pseudo-code passes `idx` by value, which would repeat indices after a
recursive call; its printed order 0, 2, 7, 3, 9, 1, 5 is the append order).
"""

from __future__ import annotations

from collections.abc import Generator, Iterable, Mapping
from dataclasses import dataclass, field, fields

import networkx as nx
import numpy as np

from conro_mj.physics.ir import HOST_ID, HOST_PORT, IRLinks
from conro_mj.robot import module as mod
from conro_mj.robot.configuration import (
    BELLY_DOWN,
    BELLY_UP,
    MODULE_DIGRAPH,
    Configuration,
    Connection,
)
from conro_mj.sense.firmware import (
    AskAdjList,
    AskId,
    Fault,
    HostCall,
    LinkEvent,
    LinkStats,
    Network,
)

__all__ = [
    "FLIPPED", "NO_ANSWER_ON_CABLE", "NO_HOST", "NO_LINK", "OFF_ROBOT", "UNREACHABLE",
    "DiscoveryResult", "ListedModule", "aux_adjlist", "build_adjlist",
    "build_configuration_matrix", "differences", "pair_ports", "run_discovery",
]

MODULE_TYPE = mod.DEFAULT_TYPE

# Eq. 1: the multiport digraph of a module, an edge from port f_i to f_j for i < j.
P = MODULE_DIGRAPH


@dataclass
class ListedModule:
    """The paper's *module* record: ID, position in the list, neighbours' positions by port.

    `route` is the list of ports the host's request takes to reach it (source routing, learnt
    during the depth-first search); `ids` is its local adjacency list as it reported it, or
    None when it never answered."""

    id: int
    idx: int
    route: tuple[int, ...]
    port: list[int | None] = field(default_factory=lambda: [None] * 4)
    ids: tuple[int | None, ...] | None = None


Search = Generator[HostCall, object, None]


@dataclass(frozen=True)
class _Recurse:
    """AUXADJLIST's recursive call (line 9), run by `_trampoline` without Python recursion."""

    module: ListedModule


def build_adjlist(modules: list[ListedModule]) -> Search:
    """BUILDADJLIST: the host's list, then the robot depth first from the module on its cable.

    A host program for `Network.run`; fills `modules` (empty on entry) in discovery order."""
    master = ListedModule(HOST_ID, 0, ())
    modules.append(master)
    first = yield AskId()
    master.ids = (first, None, None, None)
    if first is not None:
        adj = ListedModule(first, len(modules), (HOST_PORT,))
        modules.append(adj)
        yield from _trampoline(adj, modules, {HOST_ID: master, first: adj})
        master.port[HOST_PORT - 1] = adj.idx


def aux_adjlist(module: ListedModule, modules: list[ListedModule],
                index: dict[int, ListedModule]) -> Generator[HostCall | _Recurse, object, None]:
    """AUXADJLIST: ask `module` for its list; add each new neighbour and recurse; link known
    ones."""
    ids = yield AskAdjList(module.id, module.route)
    if ids is None:
        return
    module.ids = tuple(ids)
    for i, id_i in enumerate(module.ids, start=1):
        if id_i is None:
            continue
        adj = index.get(id_i)  # INLIST
        if adj is None:
            adj = ListedModule(id_i, len(modules), module.route + (i,))
            modules.append(adj)
            index[id_i] = adj
            yield _Recurse(adj)
        module.port[i - 1] = adj.idx


def _trampoline(module: ListedModule, modules: list[ListedModule],
                index: dict[int, ListedModule]) -> Search:
    """Run AUXADJLIST(module) with an explicit stack of calls, so a 1000-module snake does not
    exhaust Python's recursion limit; passes the host calls through."""
    stack = [aux_adjlist(module, modules, index)]
    value: object = None
    while stack:
        try:
            call = stack[-1].send(value)
        except StopIteration:
            stack.pop()
            value = None
            continue
        if isinstance(call, _Recurse):
            stack.append(aux_adjlist(call.module, modules, index))
            value = None
        else:
            value = yield call


def pair_ports(mine: Iterable[int], theirs: Iterable[int]) -> list[tuple[int, int]]:
    """Pair the ports by which two modules see each other, deterministically.

    A dock joins a port 1 with a port 2/3/4, so each side's port 1 is paired first with the
    other side's lowest passive port; what is left (passive-passive or active-active IR
    alignments) is paired in ascending order. Unmatched ports get no pair."""
    a, b = sorted(mine), sorted(theirs)
    pairs = []
    if 1 in a and any(s != 1 for s in b):
        s = next(s for s in b if s != 1)
        pairs.append((1, s))
        a.remove(1)
        b.remove(s)
    if 1 in b and any(j != 1 for j in a):
        j = next(j for j in a if j != 1)
        pairs.append((j, 1))
        a.remove(j)
        b.remove(1)
    pairs.extend(zip(a, b, strict=False))
    return sorted(pairs)


def linked_ports(modules: list[ListedModule], notes: list[str]) -> list[tuple[int, int, int, int]]:
    """(k, j, r, s) for each pair of ports joined, k < r list positions; oddities go to `notes`."""
    found = []
    for k, module in enumerate(modules):
        for r in sorted({r for r in module.port if r is not None and r >= k}):
            adj = modules[r]
            mine = [j for j, x in enumerate(module.port, 1) if x == r]
            if r == k:
                notes.append(f"module {module.id} sees itself on ports {mine}: ignored")
                continue
            if adj.ids is None:
                continue  # never answered: reported as missing
            theirs = [s for s, x in enumerate(adj.port, 1) if x == k]
            pairs = pair_ports(mine, theirs)
            if len(mine) != len(theirs):
                notes.append(f"module {module.id} sees module {adj.id} on ports {mine}, "
                             f"module {adj.id} sees module {module.id} on ports {theirs}")
            elif len(pairs) > 1:
                shown = ", ".join(f"{module.id}.{j}-{adj.id}.{s}" for j, s in pairs)
                notes.append(f"modules {module.id} and {adj.id} meet twice: paired {shown}")
            found.extend((k, j, r, s) for j, s in pairs)
    # a module that lists a neighbour positioned before it is handled from that side
    for k, module in enumerate(modules):
        for r in sorted({r for r in module.port if r is not None and r < k}):
            if modules[r].ids is not None and k not in modules[r].port:
                notes.append(f"module {module.id} sees module {modules[r].id}, "
                             f"which does not see it")
    return sorted(found)


def build_configuration_matrix(modules: list[ListedModule],
                               links: list[tuple[int, int, int, int]]) -> np.ndarray:
    """BUILDCONFIGURATIONMATRIX: P on the diagonal blocks, C[4k+j][4r+s] = 1 both ways per link."""
    n = len(modules)
    c = np.zeros((4 * n, 4 * n), dtype=int)
    for k in range(n):
        c[4 * k:4 * k + 4, 4 * k:4 * k + 4] = P
    for k, j, r, s in links:
        c[4 * k + j - 1, 4 * r + s - 1] = 1
        c[4 * r + s - 1, 4 * k + j - 1] = 1
    return c


@dataclass
class DiscoveryResult:
    """What the host found: the list order, adjacency lists, C1 (with host), C2 (without).

    Made by `run_discovery` (and the watch's re-discoveries). N below is the number of
    modules listed, the host not counted.

    Attributes (also the constructor's arguments, in this order):
        order: module IDs in the order the search listed them, the host (0) first: N + 1.
        adjacency: ID -> the IDs on its ports 1..4 as it reported them (None on a free
            port), or None for a module that never sent its list.
        C1: the configuration matrix with the host, a (4(N+1), 4(N+1)) int array of 0/1:
            4 rows and columns per module of `order` (ports 1..4), P (Eq. 1) on the
            diagonal blocks, 1 both ways per link.
        C2: C1 without the host's rows and columns, (4N, 4N): the paper's C2.
        messages: messages originated (`LinkStats.messages`).
        hops: first transmissions of a message over one link.
        retries: repeats after a lost frame or a silent neighbour (`LinkStats.retries`).
        link_time_s: the link time the search took, in seconds.
        complete: every powered module was discovered and answered.
        missing: modules seen as a neighbour that never sent their list.
        not_reached: powered modules the search never saw.
        probes: the GETID repeats into free ports, which no loss causes.
        notes: one line per oddity found on the way (views that disagree, two modules
            meeting twice, no answer on the host cable).
        stats: every network counter of this search (`LinkStats`).
        routes: ID -> the ports the host's request takes to reach it.
        trace: every frame on the air (`LinkEvent`), when the run was asked to keep them.
        differences: against a plan, one line each (`differences`), filled by the testbed.
    """

    order: list[int]
    adjacency: dict[int, list[int | None] | None]
    C1: np.ndarray
    C2: np.ndarray
    messages: int
    hops: int
    retries: int
    link_time_s: float
    complete: bool
    missing: list[int] = field(default_factory=list)
    not_reached: list[int] = field(default_factory=list)
    probes: int = 0
    notes: list[str] = field(default_factory=list)
    stats: LinkStats = field(default_factory=LinkStats)
    routes: dict[int, tuple[int, ...]] = field(default_factory=dict)  # id -> ports from host
    trace: list[LinkEvent] = field(default_factory=list)  # frames on the air, if asked for
    differences: list[str] = field(default_factory=list)  # against a plan, filled by the testbed

    def connections(self) -> list[Connection]:
        """The robot's port-to-port links read off C2, active side first, belly-down."""
        ids = self.order[1:]
        out = []
        n = len(ids)
        for k in range(n):
            for r in range(k + 1, n):
                block = self.C2[4 * k:4 * k + 4, 4 * r:4 * r + 4]
                for j, s in zip(*np.nonzero(block), strict=True):
                    j, s = int(j) + 1, int(s) + 1
                    if s == mod.ACTIVE_PORT and j != mod.ACTIVE_PORT:
                        out.append(Connection(ids[r], s, ids[k], j, BELLY_DOWN))
                    else:
                        out.append(Connection(ids[k], j, ids[r], s, BELLY_DOWN))
        return sorted(out)

    def anchor(self) -> tuple[int, int] | None:
        """(module, port) that answered on the host cable, read off C1's host block; None
        when no module answered."""
        if len(self.order) < 2:
            return None
        ports = np.nonzero(self.C1[0:4, 4:8])[1]
        return (self.order[1], int(ports[0]) + 1) if len(ports) else None

    def configuration(self) -> Configuration:
        """The robot without the host, in discovery order, anchored where the host cable is;
        every working IR link is belly-down relative (a belly-up/belly-down pair cannot
        talk). It holds the modules joined to the module on the cable by links that both
        of their ends reported; a listed module no such link reaches (its view and its
        neighbour's disagree, e.g. a latch opened during the search, or its list never
        came) is left out, and `notes` names it."""
        links = self.connections()
        ids = tuple(self.order[1:])
        if ids:
            joined = _joined(ids[0], links)
            ids = tuple(i for i in ids if i in joined)
            links = [c for c in links if c.a in joined and c.b in joined]
        return Configuration({i: MODULE_TYPE for i in ids}, tuple(links), ids, self.anchor())

    def to_json(self) -> dict:
        """Plain JSON-able dict (adjacency keys as strings, matrices as nested lists)."""
        return {
            "order": list(self.order),
            "adjacency": {str(k): (None if v is None else list(v))
                          for k, v in self.adjacency.items()},
            "C1": self.C1.tolist(),
            "C2": self.C2.tolist(),
            "messages": self.messages,
            "hops": self.hops,
            "retries": self.retries,
            "probes": self.probes,
            "link_time_s": self.link_time_s,
            "complete": self.complete,
            "missing": list(self.missing),
            "not_reached": list(self.not_reached),
            "notes": list(self.notes),
            "differences": list(self.differences),
        }


def _joined(start: int, links: list[Connection]) -> set[int]:
    """The modules that `links` join to `start`, itself included."""
    g = nx.Graph()
    g.add_node(start)
    g.add_edges_from((c.a, c.b) for c in links)
    return nx.node_connected_component(g, start)


def _faults(dead: Iterable[Fault] | Mapping[int, float] | None) -> list[Fault]:
    if dead is None:
        return []
    if isinstance(dead, Mapping):
        return [Fault(int(m), after_s=float(t)) for m, t in dead.items()]
    faults = list(dead)
    for f in faults:
        if not isinstance(f, Fault):
            raise TypeError(f"dead must hold Fault records or map id -> time, got {f!r}")
    return faults


def run_discovery(links: IRLinks, module_ids: Iterable[int], loss: float = 0.0, seed: int = 0,
                  dead: Iterable[Fault] | Mapping[int, float] | None = None, *,
                  max_retries: int = mod.MAX_RETRIES,
                  timeout: float = mod.MESSAGE_TIMEOUT, trace: bool = False,
                  latched: Iterable[int] | None = None) -> DiscoveryResult:
    """Power up the modules `module_ids` on the IR links, discover the robot from the host.

    `dead`: Fault records, or {module id: link time at which it stops answering};
    `trace`: keep every frame as a LinkEvent in the result (for recording); `latched`: the
    modules whose active latch is closed (then only docks count, no stray IR link; None:
    every IR link counts)."""
    net = Network(links, module_ids, loss, seed, _faults(dead),
                  max_retries=max_retries, timeout=timeout, trace=trace)
    if latched is not None:
        net.set_latched(latched)
    modules: list[ListedModule] = []
    net.run(build_adjlist(modules))
    return _result(modules, net)


def _since(now: LinkStats, before: LinkStats) -> LinkStats:
    """The counters' growth from `before` to `now` (the derived `retries` follows)."""
    return LinkStats(**{f.name: getattr(now, f.name) - getattr(before, f.name)
                        for f in fields(LinkStats)})


def _result(modules: list[ListedModule], net: Network, since: LinkStats | None = None,
            started: float = 0.0) -> DiscoveryResult:
    """The result of the search that filled `modules` on `net`. A re-discovery on a running
    network (watch.py) passes the counters and the time at its start: its counts and link
    time are its own, and modules whose power was cut are not counted as not reached."""
    notes: list[str] = []
    missing = [m.id for m in modules if m.ids is None]
    powered = set(net.modules)
    if since is not None:
        powered = {i for i in powered if net.alive(i)}
    not_reached = sorted(powered - {m.id for m in modules})
    for m in modules:
        if m.ids is None:
            route = ",".join(map(str, m.route))
            notes.append(f"no adjacency list from module {m.id} (route {route}): it or a "
                         "relay on its route stopped answering")
    if modules[0].ids == (None, None, None, None):
        notes.append("no module answers on the host cable")
    links = linked_ports(modules, notes)
    c1 = build_configuration_matrix(modules, links)
    s = net.stats if since is None else _since(net.stats, since)
    result = DiscoveryResult(
        order=[m.id for m in modules],
        adjacency={m.id: (None if m.ids is None else list(m.ids)) for m in modules},
        C1=c1, C2=c1[4:, 4:].copy(),
        messages=s.messages, hops=s.hops, retries=s.retries,
        link_time_s=net.now - started, complete=not missing and not not_reached, missing=missing,
        not_reached=not_reached, probes=s.idle_probe_retries, notes=notes, stats=s,
        routes={m.id: m.route for m in modules}, trace=net.trace or [])
    joined = set(result.configuration().modules)
    apart = [m.id for m in modules[1:] if m.ids is not None and m.id not in joined]
    if apart:
        named = ", ".join(map(str, apart))
        result.notes.append(f"module{'s' * (len(apart) > 1)} {named} answered but no link "
                            "both ends report joins it to the robot: left out of its "
                            "configuration")
    return result


# --- Plan against discovery ---------------------------------------------------------------------
def _key(c: Connection) -> tuple[tuple[int, int], tuple[int, int]]:
    return tuple(sorted(((c.a, c.port_a), (c.b, c.port_b))))


NO_HOST = "no host cable: nothing can be discovered"
NO_ANSWER_ON_CABLE = "nothing answers on the host cable"
UNREACHABLE = "unreachable: behind an unlinked dock"
OFF_ROBOT = "not on the host's robot: no dock of the plan joins it to the module on the cable"
FLIPPED = "flipped module: IR emitters meet"
NO_LINK = "no IR link: flipped or misaligned module?"
_HOST_UNKNOWN = object()  # differences() called without knowing the host cable


@dataclass(frozen=True)
class _Reach:
    """What the search reached: the modules discovered, those silent among them, the host."""

    reached: frozenset[int]
    silent: frozenset[int]
    host: object  # the plan's module on the host cable, None (no cable) or _HOST_UNKNOWN


def _active_first(c: Connection) -> Connection:
    if c.port_b == mod.ACTIVE_PORT and c.port_a != mod.ACTIVE_PORT:
        return Connection(c.b, c.port_b, c.a, c.port_a, c.orientation)
    return c


def _dock_cause(c: Connection, r: _Reach, plan: Configuration) -> str:
    """Why a planned dock was not seen, most basic cause first."""
    if r.host is None:
        return NO_HOST
    if c.a not in r.reached and c.b not in r.reached:
        return _unreached(c.a, plan, r)
    quiet = [m for m in (c.a, c.b) if m in r.silent]
    if quiet:
        return f"module {quiet[0]} did not answer"
    return FLIPPED if c.orientation == BELLY_UP else NO_LINK


def _unreached(m: int, plan: Configuration, r: _Reach) -> str:
    """Why nothing reached module m (host cable known to be there): nothing answers on
    the cable, m is on another robot of the scene, or a dock on the way has no link."""
    if r.host is not _HOST_UNKNOWN and r.host not in r.reached:
        return NO_ANSWER_ON_CABLE
    if r.host is not _HOST_UNKNOWN and r.host not in _joined(m, list(plan.connections)):
        return OFF_ROBOT
    return UNREACHABLE


def _missing_line(c: Connection, r: _Reach, plan: Configuration) -> str:
    c = _active_first(c)
    cause = _dock_cause(c, r, plan)
    if c.port_a == mod.ACTIVE_PORT:
        return f"module {c.a} docked to module {c.b} port {c.port_b} is not seen ({cause})"
    return (f"module {c.a} port {c.port_a} joined to module {c.b} port {c.port_b} "
            f"is not seen ({cause})")


def _module_cause(m: int, plan: Configuration, r: _Reach) -> str:
    """Why a module of the plan was not discovered: its own dock's cause if a neighbour was
    reached, else a silent neighbour, else that nothing leads to it."""
    docks = [c for c in plan.connections if m in (c.a, c.b)]
    for c in docks:
        other = c.b if c.a == m else c.a
        if other in r.reached and other not in r.silent:
            return _dock_cause(_active_first(c), r, plan)
    for c in docks:
        other = c.b if c.a == m else c.a
        if other in r.silent:
            return f"behind module {other}, which did not answer"
    if r.host is None:
        return NO_HOST
    return _unreached(m, plan, r)


def _extra_line(c: Connection, plan: Configuration, found: Configuration) -> str:
    ends = [(c.a, c.port_a), (c.b, c.port_b)]
    spare = [e for e in ends if e[0] not in plan.modules]
    if len(spare) == 1:
        subject = spare[0]
    elif any(p == mod.ACTIVE_PORT for _, p in ends):
        subject = next(e for e in ends if e[1] == mod.ACTIVE_PORT)
    else:
        pos = {m: i for i, m in enumerate(found.order)}
        subject = max(ends, key=lambda e: pos.get(e[0], -1))
    other = ends[1] if subject == ends[0] else ends[0]
    hint = "spare module?" if subject[0] not in plan.modules else "aligned but not docked?"
    return (f"module {subject[0]} seen on module {other[0]} port {other[1]} "
            f"but not docked in the plan ({hint})")


def differences(plan: Configuration, found: Configuration, host=_HOST_UNKNOWN,
                silent: Iterable[int] = ()) -> list[str]:
    """Where the discovered topology differs from the plan, one sorted line per difference,
    each with its cause. `host`: the plan's module on the host cable (None: no cable);
    `silent`: discovered modules that never sent their list (DiscoveryResult.missing)."""
    for name, conf in (("plan", plan), ("found", found)):
        if not isinstance(conf, Configuration):
            raise TypeError(f"{name} must be a Configuration, got {type(conf).__name__}")
    reach = _Reach(frozenset(found.modules), frozenset(silent), host)
    planned = {_key(c): c for c in plan.connections}
    seen = {_key(c): c for c in found.connections}
    lines = [_missing_line(planned[k], reach, plan)
             for k in sorted(planned.keys() - seen.keys())]
    lines += [_extra_line(seen[k], plan, found) for k in sorted(seen.keys() - planned.keys())]
    lines += [f"module {m} of the plan is not discovered ({_module_cause(m, plan, reach)})"
              for m in sorted(plan.modules.keys() - found.modules.keys())]
    lines += [f"module {m} is discovered but not in the plan"
              for m in sorted(found.modules.keys() - plan.modules.keys())]
    return lines
