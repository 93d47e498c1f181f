"""The stages composed: assembly -> model -> settle -> IR links -> discovery -> identify -> walk.

Each function takes the previous stage's plain result and passes it on; only this module
(and the command line) knows the whole chain. Discovery sees only the IR links, and
identification only the discovery result.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from conro_mj import catalog as cat
from conro_mj import identification as ident
from conro_mj import module as mod
from conro_mj.assembly import Assembly
from conro_mj.discovery import NO_HOST, DiscoveryResult, differences, run_discovery
from conro_mj.errors import InputError
from conro_mj.gait import WalkResult, heading_vector, run_gait
from conro_mj.ir import IRLinks, IRSensor
from conro_mj.model import Robot, build_model
from conro_mj.sim import Sim

SETTLE_S = 1.0  # simulated seconds the robot lies still before sensing


@dataclass
class Sensed:
    """A built, settled robot and the IR links seen at the end of settling."""

    robot: Robot
    sim: Sim
    links: IRLinks


def sense(assembly: Assembly, settle_s: float = SETTLE_S,
          friction: float | None = None) -> Sensed:
    """Build the model (floor `friction`, None: module.FLOOR_FRICTION), let it settle, and
    read the IR links from the simulated geometry."""
    robot = build_model(assembly, friction=friction)
    sim = Sim(robot)
    sim.settle(settle_s)
    return Sensed(robot, sim, IRSensor(robot).links(sim.data))


def discover_links(sensed: Sensed, loss: float = 0.0, seed: int = 0, dead=None,
                   trace: bool = False) -> DiscoveryResult:
    """Run the modules' firmware on the sensed links; compare with the plan afterwards."""
    powered = sensed.robot.docked_ids + [s.id for s in sensed.robot.assembly.spare]
    result = run_discovery(sensed.links, powered, loss=loss, seed=seed, dead=dead, trace=trace)
    plan = sensed.robot.assembly
    result.differences = differences(plan.configuration(), result.configuration(),
                                     host=None if plan.host is None else plan.host.module,
                                     silent=result.missing)
    return result


def require_host(assembly: Assembly) -> None:
    """InputError for a robot without a host cable: discovery can find nothing, so there is
    nothing to identify or walk."""
    if assembly.host is None:
        raise InputError(NO_HOST)


def discover(assembly: Assembly, loss: float = 0.0, seed: int = 0, dead=None,
             settle_s: float = SETTLE_S, trace: bool = False,
             friction: float | None = None) -> DiscoveryResult:
    """Build, settle, sense and discover an assembly (conro_mj.discover)."""
    return discover_links(sense(assembly, settle_s, friction), loss, seed, dead, trace)


def identify(config, catalog: ident.Catalog | None = None, **kwargs) -> ident.Identification:
    """Identify a discovery result, a configuration matrix, a Configuration, or an Assembly
    (which then goes through the IR layer and discovery; InputError if it has no host
    cable). Default catalog: `catalog/`."""
    if isinstance(config, Assembly):
        require_host(config)
        config = discover(config)
    return ident.identify(config, cat.load_catalog() if catalog is None else catalog, **kwargs)


@dataclass
class Walked:
    """One full run: what was discovered and identified, and how the robot walked."""

    discovery: DiscoveryResult
    identification: ident.Identification
    walk: WalkResult | None
    robot_length_m: float = 0.0
    sensed: Sensed | None = field(default=None, repr=False)


IR_PERIOD_S = mod.IR_UPDATE_PERIOD  # how often the IR layer recomputes links during a walk


def walk(assembly: Assembly, seconds: float = 20.0, catalog: ident.Catalog | None = None,
         settle_s: float = SETTLE_S, on_control=None, trace: bool = False,
         ir_period_s: float = IR_PERIOD_S, progress: bool = False,
         friction: float | None = None) -> Walked:
    """Discover and identify the robot, then run the identified entry's gait through the
    mapping. An unknown robot comes back with walk=None; a robot without a host cable is
    an InputError (nothing can be discovered).

    During the gait the IR layer recomputes the links every `ir_period_s` of simulated time;
    `on_control(sim, t, targets, links)` sees them at every control update (recording).
    `trace` keeps every discovery frame in the result; `progress` shows a bar on stderr;
    `friction` is the floor's sliding friction (None: module.FLOOR_FRICTION).
    """
    require_host(assembly)
    catalog = cat.load_catalog() if catalog is None else catalog
    sensed = sense(assembly, settle_s, friction)
    found = discover_links(sensed, trace=trace)
    who = ident.identify(found, catalog)
    if who.match is None:
        return Walked(found, who, None, sensed=sensed)
    gait = who.entry.data.gait
    length = robot_extent(sensed.sim, who.mapping, gait)
    ir = IRSensor(sensed.robot, period=ir_period_s)
    bar = _progress_bar(seconds, who.match) if progress else None

    def control(sim, t, targets):
        links = ir.update(sim.data)
        if on_control is not None:
            on_control(sim, t, targets, links)
        if bar is not None and t - bar.n >= 0.5:
            bar.update(round(t - bar.n, 1))

    try:
        result = run_gait(sensed.sim, gait, who.mapping, seconds, on_control=control)
        if bar is not None:
            bar.update(bar.total - bar.n)  # the last half second; not on an error
    finally:
        if bar is not None:
            bar.close()
    return Walked(found, who, result, length, sensed)


def _progress_bar(seconds: float, name: str):
    """A tqdm bar on stderr (when it is a terminal) counting simulated seconds of gait."""
    from conro_mj import progress

    return progress.bar(seconds, f"walking {name}", unit=" sim s",
                        bar_format="{desc}: {n:.1f}/{total:.1f} sim s |{bar}| {elapsed}")


def robot_extent(sim: Sim, mapping: dict[int, str], gait) -> float:
    """The robot's length along its gait heading: extent of its module boxes, m."""
    ref = next(m for m, r in mapping.items() if r == gait.heading_role)
    along = sim.box_corners(list(mapping)) @ heading_vector(sim, ref, gait.heading_deg)
    return float(along.max() - along.min())
