"""Discovery in a recording, on the "link_time" timeline: what the host learned and how.

`DiscoveryLogger` writes the /discovery, /world/discovery and /identification entities of the
list in record.py: one text row per frame on the air and per counted message, an arrow along
the link for every frame, the adjacency graph growing in DFS order, C1 and C2 as images, the
discovery summary and the identification. The arrows need the robot's settled port geometry,
the `Scene` the scene logger (record_scene.py) took. The text helpers here are also what the
scenario recording (record_scenario.py) prints for its frames and re-discoveries.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

from conro_mj.physics.ir import HOST_ID
from conro_mj.runs.record_scene import LINK_INSET_M, TIME_EPS_S, Scene, port_name, set_time
from conro_mj.sense.firmware import Ack, AdjList, GetAdjList, GetId, IdReply, LinkEvent

__all__ = [
    "ARROW_STUB_M", "IMAGE_PIXELS", "KIND_COLOR", "LOST_COLOR", "DiscoveryLogger",
    "adjacency_edges", "discovery_text", "frame_level", "frame_text", "graph_steps",
    "identification_text", "matrix_image", "message_text", "payload_of",
]

ARROW_STUB_M = 0.03  # length of the arrow of a frame sent into a port with no link
IMAGE_PIXELS = 128  # C1/C2 images are scaled up to about this many pixels across
KIND_COLOR = {GetId: (120, 200, 120), IdReply: (60, 160, 60), GetAdjList: (230, 120, 30),
              AdjList: (40, 120, 230), Ack: (150, 150, 150)}  # by message class; else black
LOST_COLOR = (220, 30, 30)


# --- the words and pictures of discovery --------------------------------------------------
def payload_of(e: LinkEvent):
    """The message a trace entry carried (a firmware message class), or None."""
    return getattr(e.frame, "payload", None)


def matrix_image(c: np.ndarray) -> np.ndarray:
    """A 0/1 matrix as a grey image (1 black on white), each cell scaled to square pixels.

    Args:
        c: (n, n) matrix, nonzero for 1.

    Returns:
        (n * s, n * s) uint8 image, s = max(1, IMAGE_PIXELS // n).
    """
    scale = max(1, IMAGE_PIXELS // max(1, c.shape[0]))
    img = np.where(np.asarray(c) > 0, 0, 255).astype(np.uint8)
    return np.kron(img, np.ones((scale, scale), dtype=np.uint8))


def _where(ref) -> str:
    if ref is None:
        return "nothing"
    return "host" if ref[0] == HOST_ID else f"{ref[0]}.{ref[1]}"


def _hops(e: LinkEvent, routes) -> tuple[int, int]:
    """(this hop, hops of the whole route) of a frame; 1/1 for one-hop frames."""
    p = payload_of(e)
    if isinstance(p, GetAdjList):
        return len(p.back) + 1, len(p.back) + len(p.route) + 1
    if isinstance(p, AdjList):
        n = max(len(routes.get(p.s_id, ())), len(p.route) + 1)
        return n - len(p.route), n
    return 1, 1


def _call(e: LinkEvent) -> str:
    """The frame as the paper writes the call: GETID(), ID(7), GETADJLIST(0, 7), ..."""
    p = payload_of(e)
    if isinstance(p, GetId):
        return "GETID()"
    if isinstance(p, IdReply):
        return f"ID({p.id})"
    if isinstance(p, GetAdjList):
        return f"GETADJLIST({p.m_id}, {p.s_id})"
    if isinstance(p, AdjList):
        ports = ", ".join("-" if i is None else str(i) for i in p.ports)
        return f"ADJLIST({p.m_id}, {p.s_id}: [{ports}])"
    if isinstance(p, Ack):
        return f"ACK({p.seq})"
    return e.kind  # a message discovery does not send (a watch's Changed): its class name


def frame_text(e: LinkEvent, routes) -> str:
    """One frame: command, from port, to port, hop i/n, lost."""
    i, n = _hops(e, routes)
    lost = " LOST" if e.lost else ""
    return f"{_call(e)} {_where(e.sender)} -> {_where(e.receiver)} hop {i}/{n}{lost}"


def frame_level(e: LinkEvent) -> str:
    """The TextLog level of a frame: WARN if lost, DEBUG for an ack, else INFO."""
    if e.lost:
        return "WARN"
    return "DEBUG" if isinstance(payload_of(e), Ack) else "INFO"


def message_text(e: LinkEvent, routes) -> str:
    """One counted message: command, originating module, destination module, hops."""
    p = payload_of(e)
    src = "host" if e.sender[0] == HOST_ID else str(e.sender[0])
    if isinstance(p, GetAdjList):
        dst, n = str(p.s_id), len(routes.get(p.s_id, ())) or 1
    elif isinstance(p, AdjList):
        dst, n = ("host" if p.m_id == HOST_ID else str(p.m_id)), len(routes.get(p.s_id, ())) or 1
    else:
        dst = "nothing" if e.receiver is None else (
            "host" if e.receiver[0] == HOST_ID else str(e.receiver[0]))
        n = 1
    lost = " (first hop lost)" if e.lost else ""
    return f"{_call(e)} {src} -> {dst}, {n} hop{'s' if n != 1 else ''}{lost}"


def adjacency_edges(adjacency) -> list[tuple[int, int]]:
    """Undirected module pairs named in the adjacency lists, each once, sorted."""
    out = set()
    for m, ids in adjacency.items():
        for n in ids or ():
            if n is not None and n != m:
                out.add((min(m, n), max(m, n)))
    return sorted(out)


def graph_steps(result) -> list[tuple[float, list[int], list[tuple[int, int]]]]:
    """(link time, nodes in DFS order, edges) each time the host's picture grows."""
    asked: dict[int, float] = {HOST_ID: 0.0}
    heard: dict[int, float] = {}
    for e in result.trace:
        p = payload_of(e)
        if isinstance(p, GetAdjList) and e.sender[0] == HOST_ID:
            asked.setdefault(p.s_id, e.start)
        elif e.receiver is not None and e.receiver[0] == HOST_ID and not e.lost:
            if isinstance(p, AdjList) and not p.route:
                heard.setdefault(p.s_id, e.end)
            elif isinstance(p, IdReply):
                heard.setdefault(HOST_ID, e.end)
    end = result.link_time_s
    node_t = {m: asked.get(m, end) for m in result.order}
    edge_t = {}
    for a, b in adjacency_edges(result.adjacency):
        said = min(heard.get(a, math.inf), heard.get(b, math.inf))
        edge_t[(a, b)] = max(node_t.get(a, end), node_t.get(b, end), min(said, end))
    times = sorted(set(node_t.values()) | set(edge_t.values()))
    return [(t, [m for m in result.order if node_t[m] <= t],
             sorted(e for e, te in edge_t.items() if te <= t)) for t in times]


def discovery_text(r) -> str:
    """The discovery summary (markdown) of a DiscoveryResult."""
    lines = [f"**Discovery** {'complete' if r.complete else 'INCOMPLETE'}",
             f"- DFS order: {' '.join(map(str, r.order))}",
             f"- messages {r.messages}, hops {r.hops}, retries {r.retries}, "
             f"probes of free ports {r.probes}, frames {r.stats.frames}, lost {r.stats.lost}",
             f"- link time {r.link_time_s:.3f} s"]
    lines += [f"- missing: {r.missing}"] if r.missing else []
    lines += [f"- not reached: {r.not_reached}"] if r.not_reached else []
    lines += [f"- note: {n}" for n in r.notes] + [f"- differs from plan: {d}"
                                                   for d in r.differences]
    return "\n".join(lines)


def identification_text(who, gait_source: str | None = None) -> str:
    """The identification (markdown): the match and its roles, or the nearest entries."""
    if who.match is None:
        near = ", ".join(f"{n} ({s:.2f})" for n, s in who.nearest) or "none"
        gait = ("\n\ngait: **synthesized** from the discovered structure"
                if gait_source == "synthesized" else "\n\nno gait")
        return f"**Unknown configuration**\n\nnearest: {near}{gait}\n\nkey `{who.key}`"
    roles = "\n".join(f"- module {m}: {r}" for m, r in sorted(who.mapping.items()))
    source = f"\n\ngait: **{gait_source}**" if gait_source else ""
    return (f"**Identified: {who.match}** ({who.automorphisms} automorphisms)\n\n{roles}"
            f"{source}\n\nkey `{who.key}`")


# --- the logger ---------------------------------------------------------------------------
class DiscoveryLogger:
    """Discovery and identification on one recording stream (shared with the scene logger).

    Args:
        rec: the stream.
    """

    def __init__(self, rec: rr.RecordingStream):
        self.rec = rec

    def log(self, result, scene: Scene) -> None:
        """Every frame and message on link_time, arrows along the links, the growing graph,
        C1/C2 and a summary.

        Args:
            result: a DiscoveryResult discovered with trace=True.
            scene: the settled robot the arrows are drawn on.

        Raises:
            ValueError: the result has messages but no trace.
        """
        if result.messages and not result.trace:
            raise ValueError("the discovery result has no trace: discover with trace=True")
        self._log_events(result)
        self._log_arrows(result.trace, scene)
        self._log_graph(result)
        for name in ("C1", "C2"):
            self.rec.log(f"/discovery/{name}", rr.Image(matrix_image(getattr(result, name)),
                                                        magnification_filter="Nearest"),
                         static=True)
        self.rec.log("/discovery/summary", rr.TextDocument(discovery_text(result),
                                                           media_type="text/markdown"),
                     static=True)

    def log_identification(self, who, gait_source: str | None = None) -> None:
        """The match (an Identification) and the gait's source, as a static text document."""
        text = identification_text(who, gait_source)
        self.rec.log("/identification", rr.TextDocument(text, media_type="text/markdown"),
                     static=True)

    def _log_events(self, result) -> None:
        trace = result.trace
        frames = [(e.start, frame_text(e, result.routes), frame_level(e)) for e in trace]
        msgs = [(e.start, message_text(e, result.routes), "INFO") for e in trace if e.message]
        for entity, rows in (("/discovery/frames", frames), ("/discovery/messages", msgs)):
            if rows:
                t, text, level = zip(*rows, strict=True)
                self.rec.send_columns(entity, indexes=[rr.TimeColumn("link_time",
                                                                     duration=np.array(t))],
                                      columns=rr.TextLog.columns(text=list(text),
                                                                 level=list(level)))

    def _log_arrows(self, trace, scene: Scene) -> None:
        """Per sending port: an arrow across the link (inset point to inset point, settled
        pose) while the frame is on the air, nothing between frames."""
        by_port: dict[tuple[int, int], list] = {}
        for e in trace:
            by_port.setdefault(e.sender, []).append(e)
        for sender, events in sorted(by_port.items()):
            if sender[0] == HOST_ID and scene.host_point is None:
                continue
            times, origins, vectors, colors, lengths = [], [], [], [], []
            for k, e in enumerate(events):
                origin = scene.endpoint(sender)
                if e.receiver is not None:
                    vec = scene.endpoint(e.receiver) - origin
                elif sender[0] == HOST_ID:
                    vec = np.array([0.0, 0.0, ARROW_STUB_M])
                else:
                    vec = (LINK_INSET_M + ARROW_STUB_M) * scene.port_normal[sender]
                times.append(e.start)
                origins.append(origin)
                vectors.append(vec)
                colors.append(LOST_COLOR if e.lost
                              else KIND_COLOR.get(type(payload_of(e)), (0, 0, 0)))
                lengths.append(1)
                if k + 1 == len(events) or events[k + 1].start > e.end + TIME_EPS_S:
                    times.append(e.end)
                    lengths.append(0)
            cols = rr.Arrows3D.columns(origins=np.array(origins), vectors=np.array(vectors),
                                       colors=np.array(colors, dtype=np.uint8))
            self.rec.send_columns(f"/world/discovery/{port_name(sender)}",
                                  indexes=[rr.TimeColumn("link_time", duration=np.array(times))],
                                  columns=cols.partition(lengths))

    def _log_graph(self, result) -> None:
        """The host's list growing: a node when the host first asks it, an edge once a list
        naming it has reached the host and both ends are nodes. Final state also at sim_time 0."""
        steps = graph_steps(result)
        for t, nodes, edges in steps:
            set_time(self.rec, link_time=t)
            self._log_graph_state(nodes, edges)
        final = steps[-1] if steps else (0.0, [], [])
        set_time(self.rec, sim_time=0.0, link_time=max(final[0], result.link_time_s))
        self._log_graph_state(final[1], final[2])
        self.rec.reset_time()

    def _log_graph_state(self, nodes, edges) -> None:
        labels = ["host" if n == HOST_ID else str(n) for n in nodes]
        self.rec.log("/discovery/graph",
                     rr.GraphNodes([str(n) for n in nodes], labels=labels),
                     rr.GraphEdges([(str(a), str(b)) for a, b in edges],
                                   graph_type="undirected"))
