"""Latches that open and close during a run: the scene is rebuilt and the state carried over.

MuJoCo cannot change a compiled body tree, so a latch event recompiles the scene. The design
(measured in scripts/bench_events.py, tested in tests/physics/test_latches.py):
- between events every dock of a body tree stays nested (rigid, exact);
- opening a nested dock cuts the tree there: the part beyond it becomes a tree of its own
  with a free joint at the segment it was entered by, so no module changes its body chain;
- a dock latched during the run becomes a weld equality (the loop-closing weld of a ring
  plan is one too), and stays one until the run ends: nesting it would snap the faces onto
  each other, up to the latch tolerance, in one step;
- `Sim.rebuild` carries the state: every tree's root segment keeps its world pose and
  velocity, every joint its angle, speed, servo command and target.
"""

from __future__ import annotations

import math

import numpy as np

from conro_mj.errors import InputError
from conro_mj.physics.ir import IRSensor
from conro_mj.physics.sim import Sim
from conro_mj.robot import geometry
from conro_mj.robot import module as mod
from conro_mj.robot.assembly import Assembly, Dock, ModuleSpec
from conro_mj.robot.configuration import BELLY_DOWN, BELLY_UP
from conro_mj.robot.model import Layout, Robot, Tree, compile_layout

__all__ = ["LatchError", "close_latch", "face_error", "latch_tolerance", "latched", "open_latch"]


class LatchError(InputError):
    """A latch event that cannot happen: the latch is already open, or there is no dock."""


def dock_of(lay: Layout, module: int) -> geometry.Edge | None:
    """The dock held by `module`'s active latch (seen from the active side), or None."""
    return next((e for e in lay.docks() if e.u == module), None)


def latched(robot: Robot) -> set[int]:
    """The modules whose active latch is closed (their port 1 is docked)."""
    return {e.u for e in robot.layout.docks()}


def _subtree(tree: Tree, top: int) -> tuple[list[geometry.Edge], list[geometry.Edge]]:
    """A tree's edges split into those below module `top` and the rest (order kept)."""
    below, inside = [], {top}
    for e in tree.edges:  # parents come before children
        if e.u in inside:
            inside.add(e.v)
            below.append(e)
    return below, [e for e in tree.edges if e not in below]


def _posed(sim: Sim, lay: Layout) -> Layout:
    """The layout with every tree placed where its root segment is now."""
    return Layout(tuple(Tree(t.root, t.entry, sim.segment_pose(t.root, t.entry), t.edges,
                             t.joint) for t in lay.trees), lay.welds)


def _plan(robot: Robot, lay: Layout) -> Assembly:
    """The scene's plan after an event: the same modules and host, the docks now latched
    (not re-validated: a dock latched in a run meets within the latch tolerance only)."""
    a = robot.assembly
    docks = tuple(Dock(e.u, e.v, e.port_v, e.orientation) for e in lay.docks())
    modules = tuple(a.modules) + tuple(ModuleSpec(s.id, s.type) for s in a.spare)
    return Assembly(modules, docks, a.host)


def _rebuild(sim: Sim, lay: Layout) -> None:
    angles = {m: {j: float(sim.data.qpos[h.qpos[j]]) for j in mod.JOINTS}
              for m, h in sim.robot.modules.items()}
    lay = _posed(sim, lay)
    robot = compile_layout(lay, _plan(sim.robot, lay), sim.model.opt.timestep,
                           sim.robot.friction, angles)
    sim.rebuild(robot)


def open_latch(sim: Sim, module: int) -> None:
    """Open `module`'s active latch now: its dock no longer holds (the two parts are free to
    part under gravity and motion). LatchError if the latch holds no dock."""
    lay = sim.robot.layout
    if module not in sim.robot.modules:
        raise LatchError(f"module {module} is not in the scene")
    dock = dock_of(lay, module)
    if dock is None:
        raise LatchError(f"module {module}'s latch is already open")
    key = {(dock.u, dock.port_u), (dock.v, dock.port_v)}
    welds = tuple(e for e in lay.welds if {(e.u, e.port_u), (e.v, e.port_v)} != key)
    trees = []
    for t in lay.trees:
        cut = next((e for e in t.edges if {(e.u, e.port_u), (e.v, e.port_v)} == key), None)
        if cut is None:
            trees.append(t)
            continue
        below, rest = _subtree(t, cut.v)
        rest.remove(cut)
        trees.append(Tree(t.root, t.entry, t.pose, tuple(rest), t.joint))
        trees.append(Tree(cut.v, geometry.SEGMENT_OF_PORT[cut.port_v], t.pose, tuple(below),
                          f"free{cut.v}"))
    _rebuild(sim, Layout(tuple(trees), welds))


def face_world(sim: Sim, module: int, port: int) -> np.ndarray:
    """World pose (4x4) of a port's face frame (x = outward normal)."""
    site = sim.robot.modules[module].port_site[port]
    t = np.eye(4)
    t[:3, :3] = sim.data.site_xmat[site].reshape(3, 3)
    t[:3, 3] = sim.data.site_xpos[site]
    return t


def face_error(sim: Sim, active: int, passive: int, port: int) -> tuple[float, float, str]:
    """How far `active`'s port 1 face is from docking into `passive`'s port `port`: the
    distance of the face centres (m), the rotation (deg) between the passive face's frame and
    where a dock would put it, and that dock's orientation (belly-down or belly-up, the
    nearer). Reads the simulated geometry: the latch's mechanics, not a controller's."""
    a, b = face_world(sim, active, mod.ACTIVE_PORT), face_world(sim, passive, port)
    centre = float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
    best = (math.inf, BELLY_DOWN)
    for orientation in (BELLY_DOWN, BELLY_UP):
        # where the passive face would be: the dock pose, expressed face to face
        rel = np.linalg.inv(geometry.face_pose(mod.ACTIVE_PORT)) @ geometry.dock_pose(
            mod.ACTIVE_PORT, orientation, port) @ geometry.face_pose(port)
        r = (a @ rel)[:3, :3].T @ b[:3, :3]
        angle = math.degrees(math.acos(float(np.clip((np.trace(r) - 1) / 2, -1, 1))))
        best = min(best, (angle, orientation))
    return centre, best[0], best[1]


def latch_tolerance(sim: Sim, active: int, passive: int, port: int,
                    sensor: IRSensor | None = None) -> tuple[bool, float, float]:
    """Can `active`'s latch close on (passive, port) now? -> (ok, centre_mm, angle_deg).

    ok: face centres within module.LATCH_CENTRE_TOL, the rotation within
    LATCH_ANGLE_TOL_DEG (see face_error), and the IR pair of the two faces linked
    (`sensor`: an IRSensor of sim's robot, made if None)."""
    centre, angle, _ = face_error(sim, active, passive, port)
    ok = centre <= mod.LATCH_CENTRE_TOL and angle <= mod.LATCH_ANGLE_TOL_DEG
    if ok:
        sensor = sensor or IRSensor(sim.robot, unpowered=sim.unpowered)
        ok = sensor.links(sim.data).across(active, mod.ACTIVE_PORT) == (passive, port)
    return ok, centre * 1000.0, angle


def close_latch(sim: Sim, active: int, passive: int, port: int,
                sensor: IRSensor | None = None) -> geometry.Edge:
    """Close `active`'s latch into port `port` of `passive` if `latch_tolerance` holds; the
    dock is a weld from now on. LatchError says why it cannot close."""
    lay = sim.robot.layout
    for m in (active, passive):
        if m not in sim.robot.modules:
            raise LatchError(f"module {m} is not in the scene")
    if port not in mod.PASSIVE_PORTS:
        raise LatchError(f"port {port} is not a passive port ({mod.PASSIVE_PORTS})")
    if dock_of(lay, active) is not None:
        raise LatchError(f"module {active}'s latch is already closed")
    if any((e.v, e.port_v) == (passive, port) for e in lay.docks()):
        raise LatchError(f"port {port} of module {passive} is already docked")
    host = sim.robot.assembly.host
    if host is not None and (host.module, host.port) == (passive, port):
        raise LatchError(f"port {port} of module {passive} holds the host cable")
    centre, angle, orientation = face_error(sim, active, passive, port)
    if centre > mod.LATCH_CENTRE_TOL or angle > mod.LATCH_ANGLE_TOL_DEG:
        raise LatchError(f"faces {centre * 1000:.1f} mm and {angle:.1f} deg apart (latch "
                         f"tolerance {mod.LATCH_CENTRE_TOL * 1000:g} mm, "
                         f"{mod.LATCH_ANGLE_TOL_DEG:g} deg)")
    if not latch_tolerance(sim, active, passive, port, sensor)[0]:
        raise LatchError(f"the IR pair of module {active} port 1 and module {passive} port "
                         f"{port} is not linked")
    edge = geometry.Edge(active, mod.ACTIVE_PORT, passive, port, orientation)
    _rebuild(sim, Layout(lay.trees, lay.welds + (edge,)))
    return edge
