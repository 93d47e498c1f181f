"""Role-based gaits: each role a cyclic joint motion, driven through a module -> role mapping.

In the spirit of Conro's role-based control (Stoy, Shen & Will 2002): a role is a cyclic
joint motion with a period, and a module's phase delay relative to its neighbours is part
of its role. Here every joint of a role follows offset + amplitude * sin(2 pi (t/T + phase)).
The controller never reads the assembly plan: who does what comes from the mapping alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from conro_mj.errors import InputError
from conro_mj.physics.sim import Sim
from conro_mj.physics.validity import Validity
from conro_mj.robot import module as mod

__all__ = [
    "CONTROL_PERIOD", "MAX_SECONDS", "MONITOR_PERIOD", "TIPPED_DEG", "Gait", "JointWave",
    "WalkResult", "cost_of_transport", "cost_text", "footprint_length", "heading_vector", "moved",
    "reversed_gait", "run_controller", "run_gait", "tilt_deg", "transport_cost",
]

TIPPED_DEG = 60.0  # a body up-vector further than this from vertical has tipped over
# (for a rolling ring: its plane further than this from vertical has fallen over)
CONTROL_PERIOD = mod.SERVO_COMMAND_PERIOD  # s between target updates (50 Hz)
MONITOR_PERIOD = 0.1  # s between samples of tilt and COM path (10 Hz)
MAX_SECONDS = 3600.0  # the longest run (simulated s) a command or scenario accepts: an hour
# of gait is 180000 control periods, whose commands run_gait computes at once


@dataclass(frozen=True)
class JointWave:
    """target = offset + amplitude * sin(2 pi (t / period + phase)); angles in radians."""

    amplitude: float = 0.0
    offset: float = 0.0
    phase: float = 0.0  # in cycles (0..1)

    def at(self, cycles: float, ramp: float = 1.0) -> float:
        return ramp * (self.offset + self.amplitude * math.sin(2 * math.pi * (cycles + self.phase)))


@dataclass(frozen=True)
class Gait:
    """A periodic gait: per role, per joint, a JointWave; the heading it walks along.

    `heading_role` names the module whose frame defines forward; `heading_deg` is the
    direction of travel in that module's x-y plane (0 = its +x, towards its active end).
    `rolls` marks a ring that rolls: its modules turn over by design, so "tipped" means the
    ring itself fell on its side.
    """

    period: float
    roles: dict[str, dict[str, JointWave]]
    heading_role: str
    heading_deg: float = 0.0
    ramp_s: float = 1.0
    rolls: bool = False

    def targets(self, t: float, mapping: dict[int, str]) -> dict[int, dict[str, float]]:
        """Joint targets (rad) for every mapped module at gait time t."""
        cycles = t / self.period
        ramp = min(1.0, t / self.ramp_s) if self.ramp_s > 0 else 1.0
        out = {}
        for m, role in mapping.items():
            waves = self.roles.get(role, {})
            out[m] = {j: waves[j].at(cycles, ramp) if j in waves else 0.0 for j in mod.JOINTS}
        return out

    def wave_arrays(self, mapping: dict[int, str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(amplitude, offset, phase) per mapped joint, in mapping order x mod.JOINTS; the
        vectorised form of `targets` (joints without a wave: all zero, target 0)."""
        amp, off, ph = [], [], []
        for role in mapping.values():
            waves = self.roles.get(role, {})
            for j in mod.JOINTS:
                w = waves.get(j, JointWave())
                amp.append(w.amplitude)
                off.append(w.offset)
                ph.append(w.phase)
        return np.array(amp), np.array(off), np.array(ph)


def reversed_gait(gait: Gait) -> Gait:
    """The same waves played backwards in time (every phase negated): a travelling wave
    runs the other way, a leg's stance and swing swap. Its heading is left as declared;
    which way it actually goes is for a bench run to measure (steering.calibrate)."""
    roles = {role: {j: replace(w, phase=(-w.phase) % 1.0) for j, w in waves.items()}
             for role, waves in gait.roles.items()}
    return replace(gait, roles=roles)


class _LazyTargets(Mapping):
    """The targets just commanded, as {module: {joint: rad}}, built only if a control hook
    looks at them (`row` is in mapping order x mod.JOINTS, as run_gait commands them)."""

    def __init__(self, mapping: dict[int, str], row: np.ndarray):
        self._args, self._data = (mapping, row), None

    def _get(self) -> dict:
        if self._data is None:
            mapping, row = self._args
            n = len(mod.JOINTS)
            self._data = {m: dict(zip(mod.JOINTS, row[k * n:(k + 1) * n].tolist(), strict=True))
                          for k, m in enumerate(mapping)}
        return self._data

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._get())


@dataclass
class WalkResult:
    """Locomotion metrics over a run (after settling)."""

    seconds: float
    distance_m: float  # centre-of-mass displacement along the heading
    displacement_m: float  # total horizontal displacement
    heading_error_deg: float
    speed_mps: float
    tipped: bool
    max_tilt_deg: float
    mean_power_w: float
    cost_of_transport: float | None  # over displacement_m; None: it did not move (moved)
    validity: Validity  # worst cases over the gait's steps (from the end of settling)
    com_path: np.ndarray = field(repr=False)  # sampled every MONITOR_PERIOD and at the end
    times: np.ndarray = field(repr=False)
    heading: np.ndarray = field(default=None, repr=False)  # unit horizontal vector
    max_lateral_m: float = 0.0  # furthest the COM strays sideways from the heading line
    mass_kg: float = 0.0  # of the driven modules
    robot_length_m: float = 0.0  # footprint_length at the gait's start

    @property
    def moved(self) -> bool:
        """Whether the robot moved at all in the sense every figure uses (`moved`)."""
        return moved(self.displacement_m, self.robot_length_m)

    def cost_of_transport_over(self, metres: float) -> float:
        """Mean power over m g v for a speed of `metres` in the run's time (inf when not
        forward), for other measures of the way travelled than `cost_of_transport`'s."""
        return cost_of_transport(self.mean_power_w, self.mass_kg, metres, self.seconds)


def cost_of_transport(power_w: float, mass_kg: float, metres: float, seconds: float) -> float:
    """Dimensionless cost of transport, mean mechanical power over m g v; inf when v <= 0."""
    speed = metres / seconds if seconds > 0 else 0.0
    return power_w / (mass_kg * -mod.GRAVITY[2] * speed) if speed > 1e-9 else math.inf


def cost_text(w: WalkResult) -> str:
    """The cost of transport as the text outputs (summary, recording) show it."""
    if w.cost_of_transport is None:
        return "cost of transport - (it did not move its own length)"
    return f"cost of transport {w.cost_of_transport:.2f} (over the displacement)"


def footprint_length(sim: Sim, modules, heading: np.ndarray) -> float:
    """A robot's length as every figure means it (`robot_length_m` of walk, atlas and
    scenarios): the longer side of the horizontal footprint of its module boxes, measured
    along the unit horizontal `heading` and square to it, m. A chain sidewinding across
    its heading is as long as the chain, not as wide."""
    corners = sim.box_corners(list(modules))
    across = np.array([-heading[1], heading[0], 0.0])
    return float(max(np.ptp(corners @ heading), np.ptp(corners @ across)))


def moved(displacement_m: float, robot_length_m: float) -> bool:
    """The one meaning of "the robot moved": its centre of mass travelled at least its own
    length (footprint_length) horizontally, in any direction. The atlas counts a shape that
    moved without tipping; a cost of transport exists only for a robot that moved."""
    return robot_length_m > 0 and displacement_m >= robot_length_m


def transport_cost(power_w: float, mass_kg: float, displacement_m: float, seconds: float,
                   robot_length_m: float) -> float | None:
    """The cost of transport over the displacement (mean power over m g v, v the centre
    of mass's horizontal displacement over the time), None when the robot did not move
    (`moved`): a ring rocking in place has no cost per metre, not a huge one."""
    if not moved(displacement_m, robot_length_m):
        return None
    return cost_of_transport(power_w, mass_kg, displacement_m, seconds)


def tilt_deg(xmat: np.ndarray, rolls: bool = False) -> float:
    """The largest tilt (degrees) among body orientations `xmat` (rows of 9, MuJoCo's
    xmat): the angle of a body's up axis from the vertical, or for a rolling ring how far
    its pitch axis leaves the horizontal plane (its plane from the vertical)."""
    if rolls:
        return math.degrees(math.asin(min(1.0, float(np.abs(xmat[:, 7]).max()))))
    return math.degrees(math.acos(max(-1.0, min(1.0, float(xmat[:, 8].min())))))


def heading_vector(sim: Sim, module: int, heading_deg: float, rolls: bool = False
                   ) -> np.ndarray:
    """Unit horizontal vector of a direction given in a module's x-y plane.

    For a rolling ring (`rolls`) the module's x axis stands in as the horizontal direction
    square to its pitch axis (y x world z): how far the module is turned about y, which
    depends on where on the ring it starts, then neither tilts nor flips the heading.
    """
    r = sim.data.xmat[sim.robot.modules[module].body["body"]].reshape(3, 3)
    a = math.radians(heading_deg)
    if rolls:
        x = np.cross(r[:, 1], (0.0, 0.0, 1.0))
        v = math.cos(a) * x + math.sin(a) * r[:, 1]
    else:
        v = r @ np.array([math.cos(a), math.sin(a), 0.0])
    v[2] = 0.0
    n = np.linalg.norm(v)
    if n < 1e-6:
        raise InputError(f"module {module}'s heading is vertical (the robot lies on its "
                         "side); cannot define a heading")
    return v / n


class _Meter:
    """The locomotion measurement of a run (the simulator's truth, never a controller's
    input): heading, footprint and start at the gait's start; tilt and the centre of
    mass's path sampled every MONITOR_PERIOD; the WalkResult at the end."""

    def __init__(self, sim: Sim, mapping: dict[int, str], gait_heading: tuple[int, float, bool],
                 acts: np.ndarray):
        ref, heading_deg, self.rolls = gait_heading
        self.sim, self.mapping = sim, mapping
        self.heading = heading_vector(sim, ref, heading_deg, self.rolls)
        self.length = footprint_length(sim, mapping, self.heading)
        self.start_com = sim.com()
        self.bodies = np.array([sim.robot.modules[m].body["body"] for m in mapping], dtype=int)
        # tilt: angle of the body's up axis (xmat column z, its world-z entry R[2,2]) from the
        # vertical; rolling ring: asin |R[2,1]| (pitch axis out of the horizontal plane)
        self.tilt_entry = 7 if self.rolls else 8
        self.worst = 0.0 if self.rolls else 1.0  # extreme tilt entry seen (see tilt_entry)
        sim.meter_power(acts)  # |actuator force * joint velocity|, sampled every command
        # the report covers the gait: a start state's artefacts (a perturbed ring's weld
        # pulled shut, the drop onto the floor) were settled before it
        sim.reset_validity()
        self.com_path, self.times = [self.start_com], [0.0]
        self.t0 = sim.time

    def sample(self) -> None:
        r = self.sim.data.xmat[self.bodies, self.tilt_entry]
        if self.rolls:
            self.worst = max(self.worst, float(np.abs(r).max()))
        else:
            self.worst = min(self.worst, float(r.min()))
        self.com_path.append(self.sim.com())
        self.times.append(self.sim.time - self.t0)

    def result(self) -> WalkResult:
        sim, mapping, heading = self.sim, self.mapping, self.heading
        energy = sim.work
        sim.meter_power()
        worst = min(1.0, max(-1.0, self.worst))
        max_tilt = math.degrees(math.asin(worst) if self.rolls else math.acos(worst))
        start_com, com_path = self.start_com, self.com_path
        moved = com_path[-1] - start_com
        moved[2] = 0.0
        path = np.array(com_path) - start_com
        lateral = float(np.abs(path[:, :2] @ np.array([-heading[1], heading[0]])).max())
        along = float(moved @ heading)
        total = float(np.linalg.norm(moved))
        err = math.degrees(math.acos(np.clip(along / total, -1, 1))) if total > 1e-9 else 180.0
        elapsed = sim.time - self.t0
        power = energy / elapsed if elapsed > 0 else 0.0
        mass = sum(sim.model.body_mass[b] for m in mapping
                   for b in sim.robot.modules[m].body.values())
        speed = along / elapsed if elapsed > 0 else 0.0
        cot = transport_cost(power, mass, total, elapsed, self.length)
        return WalkResult(elapsed, along, total, err, speed, max_tilt > TIPPED_DEG, max_tilt,
                          power, cot, sim.validity(), np.array(com_path), np.array(self.times),
                          heading, lateral, float(mass), self.length)


def _heading_of(gait: Gait, mapping: dict[int, str]) -> tuple[int, float, bool]:
    ref = next((m for m, r in mapping.items() if r == gait.heading_role), None)
    if ref is None:
        raise ValueError(f"no module is mapped to the heading role {gait.heading_role!r}")
    return ref, gait.heading_deg, gait.rolls


def _actuators(sim: Sim, modules) -> np.ndarray:
    return np.array([sim.robot.modules[m].actuator[j] for m in modules for j in mod.JOINTS],
                    dtype=int)


def run_gait(sim: Sim, gait: Gait, mapping: dict[int, str], seconds: float,
             on_control=None) -> WalkResult:
    """Drive the mapped modules with the gait for `seconds` and measure the locomotion.

    `on_control(sim, t, targets)` is called at every control update (recording hooks).
    """
    heading = _heading_of(gait, mapping)
    steps_per_control = sim.control_steps
    n_controls = int(round(seconds / (steps_per_control * sim.model.opt.timestep)))
    acts = _actuators(sim, mapping)
    amp, off, phase = gait.wave_arrays(mapping)
    meter = _Meter(sim, mapping, heading, acts)
    control_dt = steps_per_control * sim.model.opt.timestep
    omega = 2 * math.pi / gait.period
    phase_rad = 2 * math.pi * phase
    monitor_every = max(1, round(MONITOR_PERIOD / control_dt))
    # The gait is open loop: every command of the run, computed at once, clipped to range.
    ts = np.arange(n_controls) * control_dt
    ramps = np.minimum(1.0, ts / gait.ramp_s) if gait.ramp_s > 0 else np.ones(n_controls)
    commands = ramps[:, None] * (off + amp * np.sin(omega * ts[:, None] + phase_rad))
    commands = sim.clip_targets(acts, commands)
    acts = sim.index(acts)  # a slice when the actuators are contiguous (a cheaper write)
    times_s = ts.tolist()
    for k in range(1, n_controls + 1):
        row = commands[k - 1]
        sim.set_target_array(acts, row, clipped=True)
        if on_control is not None:
            on_control(sim, times_s[k - 1], _LazyTargets(mapping, row))
        sim.step(steps_per_control)
        if k % monitor_every == 0 or k == n_controls:
            meter.sample()
    return meter.result()


def run_controller(sim: Sim, controller, observer, mapping: dict[int, str], seconds: float,
                   heading: tuple[int, float, bool], on_control=None) -> WalkResult:
    """Drive the modules of `observer` with a closed-loop controller (control/controller.py)
    for at most `seconds`, or until `controller.done`, and measure the locomotion.

    Each control period the controller gets `observer.observe()` (the reports the host has)
    and returns joint targets. `heading` is (module, deg, rolls): the direction the run is
    measured along, as for a gait's heading role. `on_control(sim, t, targets)` as run_gait.
    """
    modules = observer.modules
    steps_per_control = sim.control_steps
    control_dt = steps_per_control * sim.model.opt.timestep
    n_controls = int(round(seconds / control_dt))
    acts = _actuators(sim, modules)
    meter = _Meter(sim, {m: mapping[m] for m in modules}, heading, acts)
    index = sim.index(acts)
    monitor_every = max(1, round(MONITOR_PERIOD / control_dt))
    obs = observer.observe()
    controller.start(obs)
    for k in range(1, n_controls + 1):
        if k > 1:
            obs = observer.observe()
        out = np.asarray(controller.act(obs), dtype=float)
        want = (len(modules), len(mod.JOINTS))
        if out.shape != want:
            raise ValueError(f"a controller returned targets of shape {out.shape} at "
                             f"t = {obs.t:.2f} s; expected {want} (modules x {mod.JOINTS})")
        if not np.isfinite(out).all():
            bad = sorted({modules[i] for i in np.argwhere(~np.isfinite(out))[:, 0]})
            raise ValueError(f"a controller returned targets that are not finite at "
                             f"t = {obs.t:.2f} s, for modules {bad}")
        row = out.reshape(-1)
        row = sim.clip_targets(acts, row)
        sim.set_target_array(index, row, clipped=True)
        if on_control is not None:
            on_control(sim, obs.t, _LazyTargets(dict.fromkeys(modules, ""), row))
        sim.step(steps_per_control)
        last = k == n_controls or controller.done
        if k % monitor_every == 0 or last:
            meter.sample()
        if last:
            break
    return meter.result()
