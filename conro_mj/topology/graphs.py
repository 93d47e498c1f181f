"""The graph representations of a Conro configuration (the paper, Sec. 3) and the matrix of Sec. 4.

Builders take a plain-data `Configuration` and return networkx graphs:

- `connectivity_graph`: a vertex per module, an edge per connection (Fig. 3.b, 4.c);
- `port_graph`: a vertex per port, edges inside a module and along connections (Fig. 3.c, 5);
- `multiport_digraph`: ports, arcs f_i -> f_j for i < j inside a module, both arcs along a
  connection (Fig. 6);
- `multiconnection_digraph`: each port split into two connection vertices, d1 (belly-down) and
  d2 (belly-up), arcs from earlier to later inside a module, both arcs along a connection between
  the d1 vertices of a belly-down dock or the d2 vertices of a belly-up one (Fig. 3.d, 7.c, 8);
- `matching_graph`: an undirected, vertex-labelled encoding for networkx's vf2pp, used to
  cross-check the canonical keys of `identify`.

Every vertex carries the module's `type` as an attribute: the type tag of Sec. 3 that tells
heterogeneous modules apart. `configuration_matrix` and `configuration_from_matrix` convert to and
from the 4N x 4N configuration matrix C2 (diagonal blocks P of Eq. 1, blocks S_{u,v} off it).
"""

from __future__ import annotations

from collections.abc import Sequence

import networkx as nx
import numpy as np

from conro_mj.robot import module as mod
from conro_mj.robot.configuration import (
    BELLY_DOWN,
    BELLY_UP,
    MODULE_DIGRAPH,
    ORIENTATIONS,
    Configuration,
    Connection,
)

__all__ = [
    "ACTIVE_PORT", "BELLY_DOWN", "BELLY_UP", "DEFAULT_TYPE", "P", "PASSIVE_PORTS", "PORTS",
    "PortEnd", "PortRef", "configuration_from_matrix", "configuration_matrix", "connection_slot",
    "connectivity_graph", "is_dock", "matching_graph", "module_digraph", "multiconnection_digraph",
    "multiport_digraph", "port_graph", "port_table", "vf2pp_isomorphic",
]

# defined once in module.py; named here too because the topology modules take them from graphs
DEFAULT_TYPE, PORTS = mod.DEFAULT_TYPE, mod.PORTS
ACTIVE_PORT, PASSIVE_PORTS = mod.ACTIVE_PORT, mod.PASSIVE_PORTS

# The multiport digraph of one module as an adjacency matrix (the paper, Eq. 1).
P = MODULE_DIGRAPH

PortRef = mod.PortRef
PortEnd = tuple[int, int, str]  # (other module, other port, orientation)


def is_dock(c: Connection) -> bool:
    """True for a Conro dock: exactly one of the two ports is the active port 1."""
    return (c.port_a == ACTIVE_PORT) != (c.port_b == ACTIVE_PORT)


def port_table(config: Configuration) -> dict[PortRef, PortEnd]:
    """(module, port) -> (other module, other port, orientation) for every used port.

    Validates the configuration: known modules, ports 1..4, known orientations, no module joined
    to itself and no port used by two connections. Raises ValueError naming what is wrong.
    """
    table: dict[PortRef, PortEnd] = {}
    for c in config.connections:
        for m in (c.a, c.b):
            if m not in config.modules:
                raise ValueError(f"connection {c} names module {m}, which is not in modules")
        for p in (c.port_a, c.port_b):
            if p not in PORTS:
                raise ValueError(f"connection {c} names port {p}; ports are 1..4")
        if c.orientation not in ORIENTATIONS:
            raise ValueError(f"connection {c} has orientation {c.orientation!r}; "
                             f"expected one of {ORIENTATIONS}")
        if c.a == c.b:
            raise ValueError(f"connection {c} joins module {c.a} to itself")
        for here, there in (((c.a, c.port_a), (c.b, c.port_b, c.orientation)),
                            ((c.b, c.port_b), (c.a, c.port_a, c.orientation))):
            if here in table:
                raise ValueError(f"port {here[1]} of module {here[0]} is used by two connections")
            table[here] = there
    return table


def _add_module_attrs(config: Configuration) -> dict[int, dict]:
    return {m: {"module": m, "type": t} for m, t in config.modules.items()}


def connectivity_graph(config: Configuration) -> nx.MultiGraph:
    """A vertex per module (attribute `type`), an edge per connection (ports as attributes).

    A multigraph, so that two modules joined twice (a loop of two) keep both edges.
    """
    port_table(config)
    g = nx.MultiGraph()
    for m, attrs in _add_module_attrs(config).items():
        g.add_node(m, **attrs)
    for c in config.connections:
        g.add_edge(c.a, c.b, ports=(c.port_a, c.port_b), orientation=c.orientation)
    return g


def port_graph(config: Configuration) -> nx.Graph:
    """The labelled port graph (Fig. 3.c, 5): vertex (module, port) with attributes `port`,
    `module`, `type`; edges between the ports of one module (kind "module") and along each
    connection (kind "connection"). Without its labels it cannot tell Fig. 4's robots apart."""
    return _port_vertices(config, nx.Graph())


def _port_vertices(config: Configuration, g):
    """Fill g with a vertex per port, i -> j (i < j) edges inside each module and both
    directions of every connection (one edge in an undirected graph)."""
    table = port_table(config)
    for m, t in config.modules.items():
        for p in PORTS:
            g.add_node((m, p), module=m, port=p, type=t)
        for i in PORTS:
            for j in PORTS:
                if i < j:
                    g.add_edge((m, i), (m, j), kind="module")
    for (m, p), (n, q, o) in table.items():
        g.add_edge((m, p), (n, q), kind="connection", orientation=o)
    return g


def module_digraph(module_type: str = DEFAULT_TYPE) -> nx.DiGraph:
    """The multiport digraph of a single module (Fig. 6.a): arcs f_i -> f_j for i < j."""
    return multiport_digraph(Configuration({0: module_type}, ()))


def multiport_digraph(config: Configuration) -> nx.DiGraph:
    """The multiport digraph (Fig. 6): vertex (module, port); arcs f_i -> f_j for i < j inside a
    module (kind "module"), which make the module rigid, and both arcs of each connection."""
    return _port_vertices(config, nx.DiGraph())


def connection_slot(orientation: str) -> int:
    """The connection vertex a dock of this orientation uses: 1 (d1) belly-down, 2 (d2) belly-up."""
    return 1 if orientation == BELLY_DOWN else 2


def multiconnection_digraph(config: Configuration) -> nx.DiGraph:
    """The multiconnection digraph (Fig. 3.d, 7.c, 8): vertex (module, port, d), d in {1, 2}.

    Inside a module the eight vertices, ordered f1d1, f1d2, f2d1, ..., f4d2, get an arc from each
    to every later one (rigid, like Fig. 6.a). A belly-down connection joins the d1 vertices of its
    two ports by both arcs, a belly-up one the d2 vertices, so the unlabelled digraphs of a
    belly-up and a belly-down dock differ.
    """
    table = port_table(config)
    g = nx.DiGraph()
    slots = [(p, d) for p in PORTS for d in (1, 2)]
    for m, t in config.modules.items():
        for p, d in slots:
            g.add_node((m, p, d), module=m, port=p, slot=d, type=t)
        for i, (p, d) in enumerate(slots):
            for q, e in slots[i + 1:]:
                g.add_edge((m, p, d), (m, q, e), kind="module")
    for (m, p), (n, q, o) in table.items():
        d = connection_slot(o)
        g.add_edge((m, p, d), (n, q, d), kind="connection", orientation=o)
    return g


def matching_graph(config: Configuration, orientations: bool = False) -> nx.Graph:
    """An undirected graph whose label-preserving isomorphisms are exactly the configuration's.

    Port vertices (module, port) labelled "type|port", the four ports of a module joined in a
    clique, and each connection subdivided by a link vertex labelled "link" (or "link|belly-up"
    etc. when `orientations`). Node attribute `label`, for `nx.vf2pp_is_isomorphic(...,
    node_label="label")`.
    """
    port_table(config)  # validates
    g = nx.Graph()
    for m, t in config.modules.items():
        for p in PORTS:
            g.add_node((m, p), label=f"{t}|{p}")
        for i in PORTS:
            for j in PORTS:
                if i < j:
                    g.add_edge((m, i), (m, j))
    for k, c in enumerate(config.connections):
        link = ("link", k)
        g.add_node(link, label=f"link|{c.orientation}" if orientations else "link")
        g.add_edge(link, (c.a, c.port_a))
        g.add_edge(link, (c.b, c.port_b))
    return g


def vf2pp_isomorphic(a: Configuration, b: Configuration, orientations: bool = False) -> bool:
    """Whether two configurations are isomorphic, by networkx vf2pp on `matching_graph`s."""
    if len(a.modules) != len(b.modules) or len(a.connections) != len(b.connections):
        return False
    return nx.vf2pp_is_isomorphic(matching_graph(a, orientations), matching_graph(b, orientations),
                                  node_label="label")


def configuration_matrix(config: Configuration, order: Sequence[int] | None = None) -> np.ndarray:
    """The 4N x 4N configuration matrix C2 (Sec. 4), modules in `order` (default config.order).

    Block (i, i) is P of Eq. 1; entry (4i+u-1, 4j+v-1) is 1 when port u of the i-th module is
    connected to port v of the j-th (both entries of a connection are set). Orientation is lost.
    """
    order = tuple(config.order if order is None else order)
    if sorted(order) != sorted(config.modules):
        raise ValueError(f"order {order} is not a permutation of the modules "
                         f"{list(config.modules)}")
    table = port_table(config)
    index = {m: i for i, m in enumerate(order)}
    n = len(order)
    c = np.zeros((4 * n, 4 * n), dtype=np.int64)
    for i in range(n):
        c[4 * i:4 * i + 4, 4 * i:4 * i + 4] = P
    for (m, p), (other, q, _o) in table.items():
        c[4 * index[m] + p - 1, 4 * index[other] + q - 1] = 1
    return c


def configuration_from_matrix(
    C, ids: Sequence[int] | None = None, module_type: str = DEFAULT_TYPE
) -> Configuration:
    """The Configuration of a configuration matrix (the paper's C2, Sec. 4).

    `C` is a 4N x 4N 0/1 matrix with P (Eq. 1) on each diagonal block and symmetric S_{u,v}
    blocks off it; `ids` names the N modules in row order (default 0..N-1). The matrix carries no
    orientation, so every connection is belly-down. Raises ValueError naming what is wrong.
    """
    c = np.asarray(C)
    if c.ndim != 2 or c.shape[0] != c.shape[1]:
        raise ValueError(f"configuration matrix must be square, got shape {c.shape}")
    if c.shape[0] % 4:
        raise ValueError(f"configuration matrix must be 4N x 4N, got {c.shape[0]} x {c.shape[1]}")
    if c.size and not np.isin(c, (0, 1)).all():
        raise ValueError("configuration matrix entries must be 0 or 1")
    c = c.astype(np.int64)
    n = c.shape[0] // 4
    ids = list(range(n)) if ids is None else list(ids)
    if len(ids) != n:
        raise ValueError(f"ids has {len(ids)} entries for a {n}-module matrix")
    if len(set(ids)) != n:
        raise ValueError(f"ids must be distinct, got {ids}")
    for i in range(n):
        block = c[4 * i:4 * i + 4, 4 * i:4 * i + 4]
        if not np.array_equal(block, P):
            raise ValueError(f"diagonal block of module {ids[i]} (rows {4 * i}..{4 * i + 3}) "
                             f"is not P of Eq. 1: {block.tolist()}")
    off = c.copy()
    for i in range(n):
        off[4 * i:4 * i + 4, 4 * i:4 * i + 4] = 0
    if not np.array_equal(off, off.T):
        r, s = np.argwhere(off != off.T)[0]
        raise ValueError(f"configuration matrix is not symmetric off its diagonal blocks: entry "
                         f"({r}, {s}) is {off[r, s]} but ({s}, {r}) is {off[s, r]}")
    for row in range(4 * n):
        if off[row].sum() > 1:
            raise ValueError(f"port {row % 4 + 1} of module {ids[row // 4]} is connected to "
                             f"{int(off[row].sum())} ports; at most one is possible")
    connections = []
    for r, s in np.argwhere(np.triu(off)):
        (i, u), (j, v) = divmod(int(r), 4), divmod(int(s), 4)
        a, pa, b, pb = ids[i], u + 1, ids[j], v + 1
        if pb == ACTIVE_PORT and pa != ACTIVE_PORT:
            a, pa, b, pb = b, pb, a, pa  # a dock is written active side first
        connections.append(Connection(a, pa, b, pb, BELLY_DOWN))
    return Configuration({m: module_type for m in ids}, tuple(connections), tuple(ids))
