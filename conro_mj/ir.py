"""The virtual infrared layer: which port pairs can talk, from simulated geometry only."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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


# --- Links from geometry ----------------------------------------------------------------

_CONTACT_DISTANCE = 0.001  # m: closer than this the faces touch; no beam angle, no ray


class IRSensor:
    """Derives IRLinks from the current MjData: emitter beams reaching receivers.

    A port pair (a, b) links when a's emitter reaches b's receiver AND b's emitter reaches
    a's receiver: within IR_RANGE, inside the emitter's beam cone and the receiver's field
    of view, faces turned towards each other, and no collision geom in between. Only pairs
    of faces within reach of each other (a spatial hash) are tested, so the cost grows
    linearly with the number of modules. The robot's dock list is never read; the host
    cable, the one link that is not infrared, comes from the assembly's `host`.
    """

    def __init__(self, robot, period: float = 0.0):
        import mujoco  # local: the link types above stay importable without MuJoCo

        from conro_mj import module as mod
        from conro_mj.model import COLLISION_GROUP

        self._mujoco = mujoco
        self.model = robot.model
        self.period = period
        self.ports: list[PortRef] = []
        emit, recv, face, body = [], [], [], []
        for m, h in robot.modules.items():
            for p in mod.PORTS:
                self.ports.append((m, p))
                emit.append(h.emitter_site[p])
                recv.append(h.receiver_site[p])
                face.append(h.port_site[p])
                body.append(int(self.model.site_bodyid[h.port_site[p]]))
        self._emit, self._recv = np.array(emit), np.array(recv)
        self._face, self._body = np.array(face), np.array(body)
        self._range = mod.IR_RANGE
        self._cos_beam = math.cos(math.radians(mod.IR_BEAM_HALF_ANGLE_DEG))
        self._cos_accept = math.cos(math.radians(mod.IR_ACCEPT_HALF_ANGLE_DEG))
        self._cell = mod.IR_RANGE + 2 * mod.IR_OFFSET  # face centres of a linkable pair
        self._groups = np.zeros(6, dtype=np.uint8)
        self._groups[COLLISION_GROUP] = 1
        host = robot.assembly.host
        self.host = None if host is None else (host.module, host.port)
        self._cache: IRLinks | None = None
        self.calls = 0

    def update(self, data) -> IRLinks:
        """Links now, recomputed only if `period` seconds of sim time have passed."""
        if self._cache is None or data.time - self._cache.time >= self.period:
            self._cache = self.links(data)
        return self._cache

    def links(self, data) -> IRLinks:
        """Recompute all links from the geometry in `data`."""
        self.calls += 1
        centres = data.site_xpos[self._face]
        normals = data.site_xmat[self._face].reshape(-1, 3, 3)[:, :, 0]
        emitters, receivers = data.site_xpos[self._emit], data.site_xpos[self._recv]
        candidates = []
        for i, j in self._nearby(centres):
            if self.ports[i][0] == self.ports[j][0]:
                continue
            if normals[i] @ normals[j] > -self._cos_accept:
                continue  # faces not turned towards each other
            d_ij = self._beam(data, i, j, emitters, receivers, normals)
            d_ji = self._beam(data, j, i, emitters, receivers, normals)
            if d_ij is not None and d_ji is not None:
                candidates.append((max(d_ij, d_ji), i, j))
        peer: dict[PortRef, PortRef] = {}
        for _, i, j in sorted(candidates):  # a port talks to its nearest partner only
            a, b = self.ports[i], self.ports[j]
            if a not in peer and b not in peer:
                peer[a], peer[b] = b, a
        if self.host is not None:
            peer[self.host] = (HOST_ID, HOST_PORT)
            peer[(HOST_ID, HOST_PORT)] = self.host
        return IRLinks(peer, float(data.time))

    def _nearby(self, centres: np.ndarray):
        """Index pairs (i < j) of faces in the same or adjacent hash cells."""
        cells: dict[tuple, list[int]] = {}
        keys = np.floor(centres / self._cell).astype(int)
        for i, k in enumerate(map(tuple, keys)):
            cells.setdefault(k, []).append(i)
        offsets = [(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)]
        for k, members in cells.items():
            for dx, dy, dz in offsets:
                other = cells.get((k[0] + dx, k[1] + dy, k[2] + dz))
                if not other:
                    continue
                for i in members:
                    for j in other:
                        if i < j and np.sum((centres[i] - centres[j]) ** 2) <= self._cell**2:
                            yield i, j

    def _beam(self, data, i, j, emitters, receivers, normals) -> float | None:
        """Distance from emitter i to receiver j if the beam arrives, else None."""
        v = receivers[j] - emitters[i]
        dist = float(np.linalg.norm(v))
        if dist > self._range:
            return None
        if dist < _CONTACT_DISTANCE:
            return dist
        u = v / dist
        if normals[i] @ u < self._cos_beam or -(normals[j] @ u) < self._cos_accept:
            return None
        geom = np.zeros(1, dtype=np.int32)
        hit = self._mujoco.mj_ray(self.model, data, emitters[i], u, self._groups, 1,
                                  int(self._body[i]), geom)
        if 0 <= hit < dist - _CONTACT_DISTANCE and self.model.geom_bodyid[geom[0]] != self._body[j]:
            return None  # something stands between emitter and receiver
        return dist
