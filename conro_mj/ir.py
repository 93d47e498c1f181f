"""The virtual infrared layer: which port pairs can talk, from simulated geometry only."""

from __future__ import annotations

from dataclasses import dataclass

HOST_ID = 0
HOST_PORT = 1  # the host looks like a module whose cable leaves its port 1 (paper, Fig. 9)

PortRef = tuple[int, int]  # (module id, port number)


@dataclass(frozen=True)
class IRLinks:
    """Working links at one instant: each (module, port) -> the (module, port) it talks to.

    Symmetric: if `peer[a] == b` then `peer[b] == a`. The host cable appears as a link
    between (HOST_ID, HOST_PORT) and the module port named in the assembly.
    """

    peer: dict[PortRef, PortRef]
    time: float = 0.0

    def across(self, module: int, port: int) -> PortRef | None:
        """The (module, port) at the far end of `port` of `module`, or None."""
        return self.peer.get((module, port))

    def pairs(self) -> list[tuple[PortRef, PortRef]]:
        """Each link once, as a sorted pair, sorted."""
        return sorted({tuple(sorted((a, b))) for a, b in self.peer.items()})
