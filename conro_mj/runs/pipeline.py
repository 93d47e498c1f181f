"""The stages composed: assembly -> model -> settle -> IR links -> discovery -> identify -> walk.

Each function takes the previous stage's plain result and passes it on; only this module
(and the command line) knows the whole chain. Discovery sees only the IR links, and
identification only the discovery result.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from conro_mj.control import catalog as cat
from conro_mj.control.gait import (
    Gait,
    WalkResult,
    cost_text,
    footprint_length,
    heading_vector,
    run_gait,
)
from conro_mj.errors import InputError, check_number
from conro_mj.physics.ir import IRLinks, IRSensor
from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.robot.assembly import Assembly
from conro_mj.robot.model import Robot, build_model
from conro_mj.sense.discovery import NO_HOST, DiscoveryResult, differences, run_discovery
from conro_mj.topology import identification as ident

__all__ = [
    "GAIT_SOURCES", "IR_PERIOD_S", "SETTLE_S", "START_JITTER_DEG", "Sensed",
    "WALK_DISCOVERY_KEYS", "Walked", "base_controller", "choose_gait", "discover", "drive",
    "discover_links", "identify", "perturb_start", "require_host", "robot_extent",
    "robot_length", "sense", "summary_lines", "walk",
]

SETTLE_S = 1.0  # simulated seconds the robot lies still before sensing
START_JITTER_DEG = 0.5  # a seeded start pose moves each joint by up to this much
GAIT_SOURCES = ("auto", "catalog", "synthesized")


@dataclass
class Sensed:
    """A built, settled robot, the IR links and the modules' tilt readings at the end of
    settling (`down`: module -> gravity's direction in its frame, see Sim.tilt)."""

    robot: Robot
    sim: Sim
    links: IRLinks
    down: dict[int, tuple[float, float, float]] = field(default_factory=dict)


def perturb_start(sim: Sim, seed, jitter_deg: float = START_JITTER_DEG) -> None:
    """Move every joint of the start pose by a seeded uniform draw within +-jitter_deg.

    `seed` is anything numpy's default_rng takes (an int, or a list such as [seed, run]),
    so a batch derives each run's start from (seed, run index) alone."""
    rng = np.random.default_rng(seed)
    start = sim.robot.assembly.joint_angles()
    sim.set_joint_angles({
        m: {j: start.get(m, (0.0, 0.0))[k] + math.radians(jitter_deg) * rng.uniform(-1, 1)
            for k, j in enumerate(mod.JOINTS)}
        for m in sim.robot.modules})


def sense(assembly: Assembly, settle_s: float = SETTLE_S, seed=None,
          friction: float | None = None) -> Sensed:
    """Build the model, let it settle, and read the IR links and the tilt sensors.

    Args:
        assembly: the robot.
        settle_s: simulated seconds to settle at most (it stops once at rest).
        seed: perturbs the start pose first (perturb_start); None keeps it exact.
        friction: the floor's sliding friction; None is module.FLOOR_FRICTION.

    Returns:
        Sensed: the robot, its Sim (state after settling), the IR links and each module's
        tilt-sensor reading (gravity's unit direction in the module frame, a 3-tuple).

    Raises:
        AssemblyError, InputError: a bad assembly or friction (from build_model).
        PhysicsDiverged: the settle went NaN or unstable.
    """
    robot = build_model(assembly, friction=friction)
    sim = Sim(robot)
    if seed is not None:
        perturb_start(sim, seed)
    sim.settle(settle_s)
    return Sensed(robot, sim, IRSensor(robot).links(sim.data), sim.tilt())


def discover_links(sensed: Sensed, loss: float = 0.0, seed: int = 0, dead=None,
                   trace: bool = False) -> DiscoveryResult:
    """Run the modules' firmware on the sensed links; compare with the plan afterwards."""
    powered = sensed.robot.docked_ids + [m for m, h in sensed.robot.modules.items() if h.spare]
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
    """Build, settle, sense and discover an assembly (conro_mj.discover).

    Args:
        assembly: the robot; the host cable names where discovery starts.
        loss: message loss rate on every IR link, in [0, 1).
        seed: the loss's random seed.
        dead: Faults (modules that stop answering) for the discovery.
        settle_s, friction: as for `sense`.
        trace: keep every frame in the result (for recordings).

    Returns:
        DiscoveryResult: order, adjacency lists, C1 (4(N+1), 4(N+1)), C2 (4N, 4N), counts.

    Raises:
        AssemblyError, InputError: a bad assembly or friction; PhysicsDiverged as for sense.
    """
    return discover_links(sense(assembly, settle_s, friction=friction), loss, seed, dead,
                          trace)


def identify(config, catalog: ident.Catalog | None = None, **kwargs) -> ident.Identification:
    """Identify a discovery result, a configuration matrix, a Configuration, or an Assembly
    (which then goes through the IR layer, discovery and the tilt sensors).

    Args:
        config: a DiscoveryResult, a C1/C2 matrix ((4N, 4N) or (4(N+1), 4(N+1)) of 0/1),
            a Configuration or an Assembly.
        catalog: the Catalog to match against; None loads `catalog/`.
        **kwargs: passed to identification.identify (e.g. `down`, the tilt readings).

    Returns:
        Identification: the matching entry's name (None if unknown), the mapping of
        physical module IDs to its roles, the canonical key, nearest entries.

    Raises:
        InputError: an Assembly without a host cable; CatalogError: a bad catalog.
        TypeError: `config` is none of the above.
    """
    if isinstance(config, Assembly):
        require_host(config)
        sensed = sense(config)
        config = discover_links(sensed)
        kwargs.setdefault("down", sensed.down)
    return ident.identify(config, cat.load_catalog() if catalog is None else catalog, **kwargs)


@dataclass
class Walked:
    """One full run: what was discovered and identified, the gait chosen, and the walk.

    `gait_source` is "catalog" (the identified entry's gait), "synthesized" (made from the
    discovered structure) or None (unknown and catalog-only: nothing walked); `mapping`
    sends each physical module to its role in `gait`. `recording` and `video` are the paths
    the caller wrote the run to (None: none). `to_json` is the run as the main command's
    --json prints it, `summary_lines` the lines it prints without."""

    discovery: DiscoveryResult
    identification: ident.Identification
    walk: WalkResult | None
    robot_length_m: float = 0.0  # gait.footprint_length at the gait's start
    sensed: Sensed | None = field(default=None, repr=False)
    gait: Gait | None = field(default=None, repr=False)
    mapping: dict[int, str] = field(default_factory=dict)
    gait_source: str | None = None
    recording: str | None = None
    video: str | None = None
    steering: object | None = None  # runs.steer.Steered of a closed-loop walk

    @property
    def footprint_m(self) -> float:
        """The old name of `robot_length_m` (the footprint's longer side, gait.footprint_length)."""
        return self.robot_length_m

    @property
    def friction(self) -> float | None:
        """The floor's sliding friction the robot walked on (None without `sensed`)."""
        return None if self.sensed is None else self.sensed.robot.friction

    def to_json(self) -> dict:
        """The run as one JSON-ready object (docs/commands.md): identification,
        gait source and mapping (module ids as strings), the discovery's summary (a part of
        DiscoveryResult.to_json), the output paths, and, when a gait ran, the walk's figures
        (rounded; a cost of transport that is not finite is null)."""
        who, w, d = self.identification, self.walk, self.discovery
        found = d.to_json()
        out = {
            "identified": who.match,
            "friction": self.friction,
            "gait_source": self.gait_source,
            "mapping": {str(m): r for m, r in sorted(self.mapping.items())},
            "nearest": [[n, s] for n, s in who.nearest],
            "discovery": {k: found[k] for k in WALK_DISCOVERY_KEYS}
            | {"link_time_s": round(d.link_time_s, 4)},
            "recording": self.recording,
            "video": self.video,
        }
        if w is None:
            return out
        return out | {
            "distance_m": round(w.distance_m, 4),
            "displacement_m": round(w.displacement_m, 4),
            "speed_mps": round(w.speed_mps, 4),
            "seconds": round(w.seconds, 3),
            "tipped": w.tipped,
            "cost_of_transport": _rounded(w.cost_of_transport, 3),
            "heading_error_deg": round(w.heading_error_deg, 2),
            "mean_power_w": round(w.mean_power_w, 4),
            "robot_length_m": round(self.robot_length_m, 4),
        } | w.validity.to_json() | ({} if self.steering is None else self.steering.to_json())


# the part of DiscoveryResult.to_json a run's JSON carries (link_time_s rounded)
WALK_DISCOVERY_KEYS = ("order", "messages", "retries", "probes", "link_time_s", "complete",
                       "not_reached")


def _rounded(x: float | None, digits: int):
    """A rounded number, or None (JSON null) when there is none or it is not finite (the
    cost of transport of a robot that did not move)."""
    return round(x, digits) if x is not None and math.isfinite(x) else None



def summary_lines(run: Walked) -> list[str]:
    """The lines the main command prints: the text of `run.to_json()`, from the same fields
    unrounded (discovery, identification or the nearest entries, the walk, the outputs)."""
    who, w, d = run.identification, run.walk, run.discovery
    near = ", ".join(f"{n} ({s:.2f})" for n, s in who.nearest) or "none"
    found = len(d.order) - 1
    lines = [f"discovered {found} module{'s' * (found != 1)} in DFS order "
             f"{' '.join(map(str, d.order))} ({d.messages} messages, {d.link_time_s:.2f} s of "
             f"link time)"]
    if d.not_reached:
        lines.append(f"incomplete: powered but not reached: {' '.join(map(str, d.not_reached))}"
                     "; only the modules found are driven (`conro-mj discover` says why)")
    roles = ", ".join(f"{m}={r}" for m, r in sorted(run.mapping.items()))
    if who.match is not None:
        lines.append(f"identified: {who.match} ({roles})")
    elif w is None:
        lines.append(f"unknown configuration: the catalog has no gait for it; nearest "
                     f"entries: {near}")
    else:
        lines.append(f"unknown configuration (nearest: {near}); synthesized a gait from its "
                     f"structure ({roles})")
    if w is not None:
        length = run.robot_length_m
        lengths = w.distance_m / length if length else 0.0
        lines.append(f"walked {w.distance_m:.3f} m in {w.seconds:.1f} s: {w.speed_mps:.3f} "
                     f"m/s ({w.speed_mps / length if length else 0.0:.3f} robot lengths/s, "
                     f"{lengths:.2f} lengths), heading error {w.heading_error_deg:.1f} deg, "
                     f"tipped: {w.tipped}")
        lines.append(f"mean mechanical power {w.mean_power_w:.3f} W, {cost_text(w)}")
        v = w.validity
        lines.append(f"physical: {v.physical} (floor {v.max_floor_penetration_mm:.2f} mm, "
                     f"modules {v.max_module_penetration_mm:.2f} mm, joints "
                     f"{v.max_joint_overshoot_deg:.2f} deg past range, welds "
                     f"{v.max_weld_gap_mm:.2f} mm / {v.max_weld_angle_deg:.2f} deg)")
        if run.steering is not None:
            lines.extend(run.steering.summary_lines())
    if run.recording is not None:
        what = "" if w is not None else " (discovery only)"
        lines.append(f"recording{what}: {run.recording}  (open with: rerun {run.recording})")
    if run.video:
        lines.append(f"video: {run.video}")
    return lines


def choose_gait(found: DiscoveryResult, who: ident.Identification, source: str = "auto",
                params=None) -> tuple[Gait, dict[int, str], str] | None:
    """The gait to run and its module -> role mapping, from the identification alone.

    Args:
      found: the discovery result (its configuration feeds synthesis).
      who: the identification of that result.
      source: "auto" (the catalog entry's gait, else one synthesized from the structure),
        "catalog" (None when the catalog does not know the robot) or "synthesized" (always).
      params: synthesis parameters (a `synthesis.SynthParams`), default its defaults.
    Returns:
      (gait, mapping, "catalog" or "synthesized"), or None.
    """
    if source not in GAIT_SOURCES:
        raise InputError(f"gait source must be one of {GAIT_SOURCES}, got {source!r}")
    if who.match is not None and source != "synthesized":
        return who.entry.data.gait, dict(who.mapping), "catalog"
    if source == "catalog":
        return None
    from conro_mj.control import synthesis

    made = synthesis.synthesize(found.configuration(), params)
    return made.gait, dict(made.roles), "synthesized"


IR_PERIOD_S = mod.IR_UPDATE_PERIOD  # how often the IR layer recomputes links during a walk


def walk(assembly: Assembly, seconds: float = 20.0, catalog: ident.Catalog | None = None,
         settle_s: float = SETTLE_S, on_control=None, trace: bool = False,
         ir_period_s: float = IR_PERIOD_S, progress: bool = False, *, seed=None,
         gait_source: str = "auto", synth_params=None,
         transform: Callable[[Gait], Gait] | None = None,
         friction: float | None = None, steer=None, calibration=None,
         controller=None, on_gait: Callable[[Walked], None] | None = None) -> Walked:
    """Discover and identify the robot, then run a gait through the mapping: the identified
    entry's, or one synthesized from the discovered structure (see choose_gait). With
    gait_source="catalog" an unknown robot comes back with walk=None; a robot without a
    host cable is an InputError (nothing can be discovered).

    With `on_control(sim, t, targets, links)` (a recording) the IR layer recomputes the links
    every `ir_period_s` of simulated time during the gait, and it sees them at every
    control update (without one they are not computed: the walk is the same);
    `on_gait(walked)` once, before the gait runs, with what was identified and chosen (the
    Walked of the end, its `walk` still None: a film's captions).
    `trace` keeps every discovery frame in the result; `progress` shows a bar on stderr;
    `seed` perturbs the start pose (perturb_start); `transform` rewrites the chosen gait
    (e.g. a sweep's scaling) before it runs; `friction` is the floor's sliding friction
    (None: module.FLOOR_FRICTION). `steer` (a runs.steer.Command) runs the gait closed loop
    instead, held to a heading or walked to a goal, after a bench calibration (or with the
    given `calibration`); the result's `steering` says how it went. `controller` (anything
    with the control/controller.py interface) drives the identified robot's modules
    instead of its gait, on their sensor reports; the gait still sets the heading the run
    is measured along.

    Args:
        assembly: the robot (it needs a host cable).
        seconds: simulated seconds of gait.
        catalog: None loads `catalog/`.
        gait_source: "auto" (catalog, else synthesized), "catalog" or "synthesized".
        synth_params: SynthParams for a synthesized gait (None: the defaults).
        settle_s, seed, friction: as for `sense`; the rest as above.

    Returns:
        Walked: the discovery, the identification, the gait's source and mapping, and the
        WalkResult (None when gait_source="catalog" and the robot is unknown); `to_json()`
        is what `conro-mj walk --json` prints.

    Raises:
        InputError: no host cable, a bad assembly, friction or gait_source.
        PhysicsDiverged: the simulation went NaN or unstable.
    """
    seconds = check_number(seconds, "a walk's seconds", low=0, strict=True)
    require_host(assembly)
    if steer is not None and controller is not None:
        raise InputError("a walk is steered or driven by a controller, not both")
    catalog = cat.load_catalog() if catalog is None else catalog
    sensed = sense(assembly, settle_s, seed, friction)
    found = discover_links(sensed, trace=trace)
    who = ident.identify(found, catalog, down=sensed.down)
    chosen = choose_gait(found, who, gait_source, synth_params)
    if chosen is None:
        return Walked(found, who, None, sensed=sensed)
    gait, mapping, source = chosen
    if transform is not None:
        gait = transform(gait)
    if on_gait is not None:
        on_gait(Walked(found, who, None, sensed=sensed, gait=gait, mapping=mapping,
                       gait_source=source))
    ir = IRSensor(sensed.robot, period=ir_period_s)
    bar = _progress_bar(seconds, who.match or "(synthesized gait)") if progress else None

    def control(sim, t, targets):
        if on_control is not None:
            on_control(sim, t, targets, ir.update(sim.data))
        if bar is not None and t - bar.n >= 0.5:
            bar.update(round(t - bar.n, 1))

    # links nobody reads are not computed (the IR layer only looks at the state)
    hook = None if on_control is None and bar is None else control

    steered = None
    try:
        if controller is None and steer is None:
            controller = base_controller(gait, mapping, source)
        if controller is not None:
            result = drive(sensed, gait, mapping, controller, seconds, seed=seed,
                           on_control=hook)
        elif steer is None:
            result = run_gait(sensed.sim, gait, mapping, seconds, on_control=hook)
        else:
            from conro_mj.runs import steer as closed_loop

            result, steered = closed_loop.run(
                sensed, found, gait, mapping, seconds, steer, assembly,
                calibration=calibration, friction=friction, settle_s=settle_s, seed=seed,
                on_control=hook, source=source)
        if bar is not None:
            bar.update(bar.total - bar.n)  # the last half second; not on an error
    finally:
        if bar is not None:
            bar.close()
    return Walked(found, who, result, result.robot_length_m, sensed, gait, mapping, source,
                  steering=steered)


def drive(sensed: Sensed, gait: Gait, mapping: dict[int, str], controller, seconds: float,
          measure_deg: float = 0.0, seed=None, on_control=None) -> WalkResult:
    """A closed-loop controller on the mapped modules' sensor reports (gait.run_controller),
    the run measured along the gait's heading turned by `measure_deg`; `seed` draws the
    sensors' noise and bias (None: 0)."""
    from conro_mj.control.gait import run_controller
    from conro_mj.sense.observe import Observer

    ref = next(m for m, r in mapping.items() if r == gait.heading_role)
    observer = Observer(sensed.sim, list(mapping), seed=0 if seed is None else seed)
    return run_controller(sensed.sim, controller, observer, mapping, seconds,
                          (ref, gait.heading_deg + measure_deg, gait.rolls),
                          on_control=on_control)


def base_controller(gait: Gait, mapping: dict[int, str], source: str | None):
    """The closed-loop controller a walk uses in place of the open-loop gait, or None: a
    synthesized ring rolls by its modules' attitudes (control/rolling.py); catalog gaits,
    loop6's and loop8's included, run as written."""
    if source == "synthesized" and gait.rolls:
        from conro_mj.control.rolling import RingRoller

        return RingRoller(len(mapping))
    return None


def _progress_bar(seconds: float, name: str):
    """A tqdm bar on stderr (when it is a terminal) counting simulated seconds of gait."""
    from conro_mj import progress

    return progress.bar(seconds, f"walking {name}", unit=" sim s",
                        bar_format="{desc}: {n:.1f}/{total:.1f} sim s |{bar}| {elapsed}")


def robot_length(sim: Sim, mapping: dict[int, str], gait) -> float:
    """`robot_length_m` of the mapped robot about to run `gait`: gait.footprint_length, the
    longer side of its footprint, along or across the gait's heading, m."""
    ref = next(m for m, r in mapping.items() if r == gait.heading_role)
    return footprint_length(sim, mapping, heading_vector(sim, ref, gait.heading_deg,
                                                         gait.rolls))


def robot_extent(sim: Sim, mapping: dict[int, str], gait, across: bool = False) -> float:
    """The robot's extent along its gait heading (or, `across`, at right angles to it):
    one side of the footprint whose longer side is `robot_length`, m."""
    ref = next(m for m, r in mapping.items() if r == gait.heading_role)
    h = heading_vector(sim, ref, gait.heading_deg, gait.rolls)
    if across:
        h = np.array([-h[1], h[0], 0.0])
    along = sim.box_corners(list(mapping)) @ h
    return float(along.max() - along.min())
