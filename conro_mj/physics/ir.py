"""The virtual infrared layer: which port pairs can talk, and what each receiver hears
(received strength, for guided docking), from simulated geometry only.

IRSensor is a little over 200 lines: links and strengths share the per-face lookups and
the ray test, so they stay one class."""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from conro_mj.robot import module as mod

__all__ = [
    "HOST_ID", "HOST_PORT", "NEIGHBOUR_SKIN", "SMALL_ROBOT_FACES", "IRLinks", "IRSensor", "PortRef",
    "strength_model",
]

HOST_ID = 0
HOST_PORT = 1  # the host looks like a module whose cable leaves its port 1 (paper, Fig. 9)

PortRef = mod.PortRef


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
SMALL_ROBOT_FACES = 64  # up to 16 modules: test all face pairs at once instead of hashing
# The Verlet list's margin beyond the linking cell (m): wider lists are rebuilt less often
# but filtered at more pairs per call (an algorithm's parameter, not a physical one).
NEIGHBOUR_SKIN = 0.1


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of two (k, 3) arrays (no Python-level dispatch: hot path)."""
    return np.add.reduce(a * b, 1)


class IRSensor:
    """Derives IRLinks from the current MjData: emitter beams reaching receivers.

    A port pair (a, b) links when a's emitter reaches b's receiver AND b's emitter reaches
    a's receiver: within IR_RANGE, inside the emitter's beam cone and the receiver's field
    of view, faces turned towards each other, and no collision geom in between. Only pairs
    of faces within reach of each other (a spatial hash) are tested, so the cost grows
    linearly with the number of modules. The robot's dock list is never read; the host
    cable, the one link that is not infrared, comes from the assembly's `host`.

    An unpowered module is dark: its emitters send nothing and its receivers hear nothing,
    so it takes part in no link and no strength. `unpowered` is read at every call (pass
    the Sim's own set, `sim.unpowered`, so a power cut applies from then on).
    """

    def __init__(self, robot, period: float = 0.0, unpowered: Collection[int] = ()):
        import mujoco  # local: the link types above stay importable without MuJoCo

        from conro_mj.robot.model import COLLISION_GROUP

        self._mujoco = mujoco
        self.model = robot.model
        self.period = period
        self.unpowered = unpowered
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
        # one gather each per call: face centres, emitters and receivers from site_xpos;
        # each face frame's x column (its outward normal) from the flat site_xmat
        self._sites = np.concatenate((self._face, self._emit, self._recv))
        self._normal_at = self._face[:, None] * 9 + np.array([0, 3, 6])
        self._range = mod.IR_RANGE
        self._contact_lateral = mod.IR_CONTACT_LATERAL
        self._cos_beam = math.cos(math.radians(mod.IR_BEAM_HALF_ANGLE_DEG))
        self._cos_accept = math.cos(math.radians(mod.IR_ACCEPT_HALF_ANGLE_DEG))
        self._cell = mod.IR_RANGE + 2 * mod.IR_OFFSET  # face centres of a linkable pair
        self._groups = np.zeros(6, dtype=np.uint8)
        self._groups[COLLISION_GROUP] = 1
        host = robot.assembly.host
        self.host = None if host is None else (host.module, host.port)
        self._module = np.array([m for m, _ in self.ports])
        # the port holding the host cable carries the cable link, not an IR one
        self._cabled = np.array([p == self.host for p in self.ports], dtype=bool)
        self._offsets = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1)
                                  for z in (-1, 0, 1)], dtype=np.int64)
        small = len(self.ports) <= SMALL_ROBOT_FACES
        self._all_pairs = np.triu_indices(len(self.ports), k=1) if small else None
        self._sense_range = mod.IR_SENSE_RANGE
        self._recess = mod.IR_RECESS
        self._index = {p: i for i, p in enumerate(self.ports)}
        self._cache: IRLinks | None = None
        self._list: tuple[np.ndarray, np.ndarray] | None = None  # Verlet list (_nearby)
        self._list_at: np.ndarray | None = None  # the face centres it was built at
        self._half_skin_sq = (NEIGHBOUR_SKIN / 2) ** 2
        self.calls = 0

    def update(self, data) -> IRLinks:
        """Links now, recomputed only if `period` seconds of sim time have passed."""
        if self._cache is None or not 0 <= data.time - self._cache.time < self.period:
            self._cache = self.links(data)
        return self._cache

    def links(self, data) -> IRLinks:
        """Recompute all links from the geometry in `data`."""
        self.calls += 1
        n = len(self.ports)
        at = data.site_xpos[self._sites]
        centres, emitters, receivers = at[:n], at[n:2 * n], at[2 * n:]
        normals = np.take(data.site_xmat, self._normal_at)  # column x of each face frame
        i, j = self._lit(*self._nearby(centres))
        keep = _dot(normals[i], normals[j]) <= -self._cos_accept  # faces turned to each other
        i, j = i[keep], j[keep]
        k = len(i)
        # both directions in one pass: [i -> j, j -> i]
        ok, dist, ray = self._beams(np.concatenate((i, j)), np.concatenate((j, i)), emitters,
                                    receivers, normals)
        linked = ok[:k] & ok[k:]
        for q in (linked & (ray[:k] | ray[k:])).nonzero()[0]:  # faces apart: nothing between?
            a, b = int(i[q]), int(j[q])
            linked[q] = not (
                (ray[q] and not self._clear(data, a, b, emitters, receivers, dist[q]))
                or (ray[k + q] and not self._clear(data, b, a, emitters, receivers,
                                                   dist[k + q])))
        keep = linked.nonzero()[0]
        i, j, d = i[keep], j[keep], np.maximum(dist[keep], dist[k + keep])
        order = np.lexsort((j, i, d))  # nearest first (ties by index)
        peer: dict[PortRef, PortRef] = {}
        ports = self.ports
        for a, b in zip(i[order].tolist(), j[order].tolist(), strict=True):
            pa, pb = ports[a], ports[b]
            if pa not in peer and pb not in peer:  # a port talks to its nearest partner only
                peer[pa], peer[pb] = pb, pa
        if self.host is not None:
            peer[self.host] = (HOST_ID, HOST_PORT)
            peer[(HOST_ID, HOST_PORT)] = self.host
        return IRLinks(peer, float(data.time))

    def strengths(self, data) -> dict[PortRef, dict[PortRef, float]]:
        """Received strengths now: receiver (module, port) -> {emitter (module, port): s}
        for every emitter of another module it hears (s > 0, see strength_model; the ports
        holding the host cable take no part). Occlusion by collision geoms as for links."""
        n = len(self.ports)
        e, r = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        e, r = e.ravel(), r.ravel()
        keep = (self._module[e] != self._module[r]) & ~self._cabled[e] & ~self._cabled[r]
        e, r = self._lit(e[keep], r[keep])
        pe, pr = data.site_xpos[self._emit[e]], data.site_xpos[self._recv[r]]
        pv = pr - pe
        near = _dot(pv, pv) <= self._sense_range**2
        e, r = e[near], r[near]
        s = self._strength_pairs(data, e, r)
        out: dict[PortRef, dict[PortRef, float]] = {}
        for k in np.flatnonzero(s > 0):
            out.setdefault(self.ports[r[k]], {})[self.ports[e[k]]] = float(s[k])
        return out

    def strength(self, data, receiver: PortRef, emitter: PortRef) -> float:
        """What one receiver reads from one emitter now (0 if it hears nothing of it)."""
        e, r = self._index[emitter], self._index[receiver]
        if (self._module[e] == self._module[r] or self._cabled[e] or self._cabled[r]
                or {emitter[0], receiver[0]} & set(self.unpowered)):
            return 0.0
        return float(self._strength_pairs(data, np.array([e]), np.array([r]))[0])

    def _strength_pairs(self, data, e: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Strengths emitter e[k] -> receiver r[k] (indices into self.ports), with one
        mj_ray per pair that would read more than zero."""
        normals = data.site_xmat[self._face][:, [0, 3, 6]]
        emitters, receivers = data.site_xpos[self._emit], data.site_xpos[self._recv]
        v = receivers[r] - emitters[e]
        dist = np.sqrt(_dot(v, v))
        touching = self._touching(normals[e], v, dist)
        # the angles are those of the line between the recessed LED and photodiode, each
        # IR_RECESS behind its face: well defined even when the faces touch
        w = v + self._recess * (normals[e] - normals[r])
        wn = np.sqrt(_dot(w, w))
        # no direction between them, or faces pressed together: the faces' opposition
        close = (wn < _CONTACT_DISTANCE) | touching
        u = w / np.where(close, 1.0, wn)[:, None]
        opposed = -_dot(normals[e], normals[r])
        ce = np.where(close, opposed, _dot(normals[e], u))
        cr = np.where(close, opposed, -_dot(normals[r], u))
        s = strength_model(dist, ce, cr)
        for k in np.flatnonzero((s > 0) & ~touching):
            if not self._clear(data, int(e[k]), int(r[k]), emitters, receivers, dist[k]):
                s[k] = 0.0
        return s

    def _lit(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The face pairs (indices into self.ports) whose modules both have power."""
        if not self.unpowered:
            return i, j
        dark = np.isin(self._module, list(self.unpowered))
        keep = ~dark[i] & ~dark[j]
        return i[keep], j[keep]

    def _nearby(self, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Index pairs (i < j) of faces of two modules, neither holding the host cable,
        within one cell size of each other, read off a Verlet list: the pairs within cell +
        NEIGHBOUR_SKIN when it was built, rebuilt once some face has moved more than half
        the skin since (until then no pair can have come within the cell without being on
        the list, so the result is exact)."""
        moved = None if self._list is None else centres - self._list_at
        if moved is None or float(np.maximum.reduce(_dot(moved, moved))) > self._half_skin_sq:
            i, j = self._pairs_within(centres, self._cell + NEIGHBOUR_SKIN)
            keep = (self._module[i] != self._module[j]) & ~self._cabled[i] & ~self._cabled[j]
            self._list = i[keep], j[keep]
            self._list_at = centres.copy()
        i, j = self._list
        gap = centres[i] - centres[j]
        close = _dot(gap, gap) <= self._cell**2
        return i[close], j[close]

    def _pairs_within(self, centres: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """Index pairs (i < j) of faces within `reach` of each other. A spatial hash keeps
        the cost linear in the number of faces; below SMALL_ROBOT_FACES one distance matrix
        is cheaper than the hash's fixed cost."""
        if self._all_pairs is not None:
            i, j = self._all_pairs
            gap = centres[i] - centres[j]
            close = _dot(gap, gap) <= reach**2
            return i[close], j[close]
        keys = np.floor(centres / reach).astype(np.int64)
        keys -= keys.min(axis=0) - 1  # all >= 1, so key + offset >= 0
        span = int(keys.max()) + 2
        code = (keys[:, 0] * span + keys[:, 1]) * span + keys[:, 2]
        order = np.argsort(code, kind="stable")
        sorted_code = code[order]
        probe = code[:, None] + (self._offsets[:, 0] * span + self._offsets[:, 1]) * span \
            + self._offsets[:, 2]  # (faces, 27) codes of neighbouring cells
        lo = np.searchsorted(sorted_code, probe, side="left").ravel()
        hi = np.searchsorted(sorted_code, probe, side="right").ravel()
        counts = hi - lo
        total = int(counts.sum())
        owner = np.repeat(np.repeat(np.arange(len(code)), probe.shape[1]), counts)
        starts = np.repeat(lo - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
        other = order[np.arange(total) + starts]
        keep = owner < other
        i, j = owner[keep], other[keep]
        gap = centres[i] - centres[j]
        close = _dot(gap, gap) <= reach**2
        return i[close], j[close]

    def _beams(self, i, j, emitters, receivers, normals):
        """Whether the beam geometry works from emitter i to receiver j, their distance, and
        whether a ray cast must still confirm that nothing stands in between."""
        v = receivers[j] - emitters[i]
        dist = np.sqrt(_dot(v, v))
        touching = self._touching(normals[i], v, dist)
        u = v / np.where(dist < _CONTACT_DISTANCE, 1.0, dist)[:, None]
        aimed = (_dot(normals[i], u) >= self._cos_beam) & (
            -_dot(normals[j], u) >= self._cos_accept)
        ok = (dist <= self._range) & (touching | aimed)
        return ok, dist, ok & ~touching

    def _touching(self, normals: np.ndarray, v: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Emitter faces (normals, (k, 3)) pressed on their receivers (v: emitter to receiver,
        (k, 3); dist its length): no gap along the emitter's normal and the photodiode within
        the LED's lens (a face pressed on another slid sideways by a millimetre still links)."""
        along = _dot(normals, v)
        lateral = np.sqrt(np.maximum(dist**2 - along**2, 0.0))
        return (np.abs(along) < _CONTACT_DISTANCE) & (lateral < self._contact_lateral)

    def _clear(self, data, i, j, emitters, receivers, dist) -> bool:
        """No collision geom between emitter i and receiver j (a ray cast)."""
        u = (receivers[j] - emitters[i]) / dist
        geom = np.zeros(1, dtype=np.int32)
        hit = self._mujoco.mj_ray(self.model, data, emitters[i], u, self._groups, 1,
                                  int(self._body[i]), geom)
        return not (0 <= hit < dist - _CONTACT_DISTANCE
                    and self.model.geom_bodyid[geom[0]] != self._body[j])


def strength_model(dist, cos_emitter, cos_receiver):
    """The received strength (module.py, "Received strength"): 1 at contact and aligned,
    falling as inverse-square with distance (saturating below IR_STRENGTH_NEAR) and as
    cos^k with each angle off an axis (IRSensor measures the angles between the recessed
    LED and photodiode, IR_RECESS behind their faces); 0 below IR_SENSE_FLOOR (so beyond
    IR_SENSE_RANGE) or outside the IR_SENSE_HALF_ANGLE_DEG cones. Arrays or floats in, an
    array out."""
    dist, ce, cr = (np.asarray(x, dtype=float) for x in (dist, cos_emitter, cos_receiver))
    cut = math.cos(math.radians(mod.IR_SENSE_HALF_ANGLE_DEG))
    ok = (dist <= mod.IR_SENSE_RANGE) & (ce >= cut) & (cr >= cut)
    aim = (np.clip(ce, 0, 1) * np.clip(cr, 0, 1)) ** mod.IR_STRENGTH_EXPONENT
    s = np.where(ok, aim / (1.0 + (dist / mod.IR_STRENGTH_NEAR) ** 2), 0.0)
    return np.where(s >= mod.IR_SENSE_FLOOR, s, 0.0)
