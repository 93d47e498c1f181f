"""A robot's configuration as plain data: modules and port-to-port connections.

This is what identification consumes. It is built from a discovery result (what the robot
found out about itself) or from an assembly's plan (catalog reference robots); it holds no
geometry and no simulation state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "BELLY_DOWN", "BELLY_UP", "MODULE_DIGRAPH", "ORIENTATIONS", "Anchor", "Configuration",
    "Connection",
]

BELLY_DOWN = "belly-down"
BELLY_UP = "belly-up"
ORIENTATIONS = (BELLY_DOWN, BELLY_UP)
# The module digraph of the paper's Eq. 1: arcs f_i -> f_j for i < j (one module's block of a
# configuration matrix).
MODULE_DIGRAPH = np.triu(np.ones((4, 4), dtype=np.int64), k=1)


@dataclass(frozen=True, order=True)
class Connection:
    """Port `port_a` of module `a` joined to port `port_b` of module `b`.

    For a Conro dock one of the two ports is 1 (the active connector). `orientation` is
    the relative orientation of the two modules (belly-up when one is turned over).
    """

    a: int
    port_a: int
    b: int
    port_b: int
    orientation: str = BELLY_DOWN


Anchor = tuple[int, int]  # (module id, port): where the host cable is plugged in


@dataclass(frozen=True)
class Configuration:
    """Modules (id -> type, in a meaningful order, e.g. discovery order) and connections.

    `anchor` is the module and port the host cable is plugged into, when known: the one
    physical mark that tells apart modules structure alone cannot (the eight of a ring), so
    every choice among automorphisms is made relative to it (see identification.py).
    """

    modules: dict[int, str]
    connections: tuple[Connection, ...]
    order: tuple[int, ...] = field(default=())
    anchor: Anchor | None = None

    def __post_init__(self):
        if not self.order:
            object.__setattr__(self, "order", tuple(self.modules))

    def ports(self) -> dict[int, list[int | None]]:
        """Adjacency list: module id -> neighbour id on ports 1..4 (None when free)."""
        adj: dict[int, list[int | None]] = {m: [None] * 4 for m in self.modules}
        for c in self.connections:
            adj[c.a][c.port_a - 1] = c.b
            adj[c.b][c.port_b - 1] = c.a
        return adj
