"""The one owner of MjModel/MjData: reset, servo targets, stepping, divergence checks.

Sim is longer than 200 lines on purpose: it is the only object that touches MjData (the
brief's rule), so every read and write of the physics state is one of its methods."""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np

from conro_mj.physics.validity import Validity
from conro_mj.robot import module as mod
from conro_mj.robot.geometry import box_corners, rotation_to_quat
from conro_mj.robot.model import VALIDITY_SENSOR, WELD_SENSOR, Robot

__all__ = ["PhysicsDiverged", "Sim"]

REST_LINEAR_SPEED = 0.005  # m/s: a body slower than this is at rest
REST_ANGULAR_SPEED = 0.1  # rad/s: a joint or body turning slower than this is at rest


_INSTABILITY_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)


_SUM = np.add.reduce  # without ndarray.sum's Python wrapper: the checks run every step
_METER_ROWS = 256  # metered samples kept before they are folded into the work sum
_HISTORY_HEAD = 2  # values before the readings' times in a sensor's history (MuJoCo's layout)


def weld_turn(relative: np.ndarray, relpose: np.ndarray) -> np.ndarray:
    """The sine of half the angle of MuJoCo's rotational weld residual, per row of
    `relative` (unit quaternions w, x, y, z: the second body's orientation in the first's)
    for a weld whose relative pose turns by `relpose`: the norm of the residual's vector
    part, sqrt(1 - w^2), w = relative . relpose its scalar part."""
    w = relative @ relpose
    return np.sqrt(np.maximum(0.0, 1.0 - w * w))


def _turn_deg(half_sine: float) -> float:
    """The angle (deg) whose half has this sine (weld_turn's figure)."""
    return math.degrees(2.0 * math.asin(min(1.0, half_sine)))


def _weld_key(e) -> frozenset:
    """A weld's two faces, whichever way round it was written."""
    return frozenset(((e.u, e.port_u), (e.v, e.port_v)))


def _as_index(idx) -> slice | np.ndarray:
    """A contiguous, increasing index list as a slice (a view, cheaper than fancy indexing)."""
    a = np.asarray(idx, dtype=int)
    if a.size and np.array_equal(a, np.arange(a[0], a[0] + a.size)):
        return slice(int(a[0]), int(a[0]) + a.size)
    return a


class PhysicsDiverged(RuntimeError):
    """The simulation produced NaN/Inf or MuJoCo raised an instability warning."""


class Sim:
    """Simulation of one compiled Robot. Servo targets are slew-limited to SERVO_SPEED.

    Each servo is a MuJoCo integrator actuator: its activation is the commanded angle and
    its control the slew velocity. `step(n)` sets, once per call, the velocity that brings
    each command to its target by the end of the n steps, within +-SERVO_SPEED, then runs
    the n steps in one MuJoCo call. Optionally meters the servos' mechanical work
    (`meter_power`): |force * joint velocity| summed over the metered actuators, sampled
    at the end of each `step` call and held over its n steps (a Riemann sum at the
    command rate; see docs/performance.md for its measured agreement with per-step sampling).

    Args:
        robot: what build_model returned; Sim makes its own MjData.

    Raises:
        ValueError: an actuator without exactly one activation (not a servo model).
        PhysicsDiverged: from `step` and `run` once the state goes NaN or unstable.
    """

    def __init__(self, robot: Robot):
        self._bind(robot)
        self.work = 0.0  # J, metered mechanical work since meter_power()
        self.unpowered: set[int] = set()  # modules whose power is cut (cut_power)
        self.reset()

    def _bind(self, robot: Robot) -> None:
        """Own this robot's model with fresh MjData and the lookups the hot paths use."""
        self.robot = robot
        self.model = robot.model
        self.data = mujoco.MjData(self.model)
        owner = robot.module_of_body()[self.model.geom_bodyid]
        self._geom_module = np.where(owner >= 0, owner, np.nan)  # NaN: the floor's geom
        self._targets = np.zeros(self.model.nu)
        self._lo, self._hi = self.model.actuator_actrange.T.copy()  # the joint ranges
        self._meter: slice | np.ndarray | None = None
        self._dt = float(self.model.opt.timestep)
        # views of MjData's buffers (the hot paths read them after every step)
        self._ctrl, self._qpos, self._xipos = self.data.ctrl, self.data.qpos, self.data.xipos
        self._force, self._velocity = self.data.actuator_force, self.data.actuator_velocity
        # metered samples not yet summed: |force| and |velocity| rows, each held `scale` s
        self._forces = np.empty((_METER_ROWS, self.model.nu))
        self._velocities = np.empty((_METER_ROWS, self.model.nu))
        self._scales: list[float] = []
        if not np.array_equal(self.model.actuator_actadr, np.arange(self.model.nu)):
            raise ValueError("every actuator must have exactly one activation, in order")
        self._act = self.data.act
        self._warnings = self.data.warning.number
        self._slew = np.empty(self.model.nu)
        docked = [b for m in robot.docked_ids for b in robot.modules[m].body.values()]
        # body-index order (the body tree is built from structure alone), not module-ID
        # order, so relabelled copies sum the COM in the same order: identical distances
        self._com_bodies = np.array(sorted(docked), dtype=int)
        self._com_mass = self.model.body_mass[self._com_bodies]
        self._com_total = self._com_mass.sum()
        self._bind_validity()

    def _bind_validity(self) -> None:
        """Find the validity sensors (model.py adds them, contiguous) and the weld rows, and
        zero the worst cases the steps accumulate."""
        m = self.model
        kinds: dict[str, list[int]] = {"floor": [], "modules": [], "limit": []}
        for i in range(m.nsensor):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SENSOR, i) or ""
            if name.startswith(VALIDITY_SENSOR):
                rest = name[len(VALIDITY_SENSOR):]
                kinds[next(k for k in kinds if rest.startswith(k))].append(int(m.sensor_adr[i]))
        adrs = sorted(a for v in kinds.values() for a in v)
        self._validity_before = Validity()
        if not adrs:
            self._metered = False
            return
        lo, hi = adrs[0], adrs[-1] + 1
        if adrs != list(range(lo, hi)):
            raise ValueError("the validity sensors must be one contiguous block of scalars")
        self._metered = True  # the readings are in the sensors' histories (_bind_history)
        self._low = np.zeros(hi - lo)  # the lowest reading of each since the report began
        self._vat = {k: np.array(v, dtype=int) - lo for k, v in kinds.items()}
        self._bind_history(sorted(i for i in range(m.nsensor) if lo <= m.sensor_adr[i] < hi))
        welds = self.robot.layout.welds if self.robot.layout is not None else ()
        if len(welds) != m.neq or np.any(m.eq_type != mujoco.mjtEq.mjEQ_WELD):
            raise ValueError("the validity report knows the layout's welds only")
        self._weld_gap = np.zeros(len(welds))  # m
        self._weld_turn = np.zeros(len(welds))  # sin of half the angle
        # a weld latched during the run counts from when its faces first meet (the latch
        # pulls them together from within its tolerance), or LATCH_PULL_IN_S after it closed
        self._weld_pending = np.zeros(len(welds), dtype=bool)
        self._weld_deadline = np.zeros(len(welds))
        self._bind_weld_history(len(welds))

    def rebuild(self, robot: Robot) -> None:
        """Go on with another compiled scene of the same modules (a latch opened or closed),
        carrying the state across: every tree's root segment at its world pose and velocity,
        the joints' angles and speeds, the servo commands and targets, the time, cut power.

        Bodies keep their world poses to rounding (a new tree's free joint is placed where
        its root segment was; everything below it follows from the same joint angles) and
        their velocities (the root's 6-D velocity, then the same joint speeds). The metered
        work is kept; metering stops (the actuator indices change)."""
        old_m, old_d, old = self.model, self.data, self.robot
        if set(robot.modules) != set(old.modules):
            raise ValueError("a rebuild keeps the same modules")
        mujoco.mj_forward(old_m, old_d)  # after mj_step, xpos & co. lag qpos by one step
        pose, vel = {}, {}
        v6 = np.zeros(6)
        for tree in robot.layout.trees:
            b = old.modules[tree.root].body[tree.entry]
            pose[tree.root] = (old_d.xpos[b].copy(), old_d.xquat[b].copy())
            mujoco.mj_objectVelocity(old_m, old_d, mujoco.mjtObj.mjOBJ_BODY, b, v6, 0)
            # that is the velocity at the body's centre of mass; a free joint's linear
            # velocity is that of the body's origin, its angular one in the body's frame
            origin = v6[3:] + np.cross(v6[:3], old_d.xpos[b] - old_d.xipos[b])
            vel[tree.root] = (origin, old_d.xmat[b].reshape(3, 3).T @ v6[:3])
        joints = {(m, j): (old_d.qpos[h.qpos[j]], old_d.qvel[h.dof[j]], old_d.act[h.actuator[j]],
                           self._targets[h.actuator[j]])
                  for m, h in old.modules.items() for j in mod.JOINTS}
        time, work, validity = float(old_d.time), self.work, self.validity()
        pulling = ({_weld_key(e): self._weld_deadline[k] for k, e in enumerate(old.layout.welds)
                    if self._weld_pending[k]}
                   if self._metered and old.layout is not None else {})
        self._bind(robot)
        self._validity_before = validity
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.time = time
        for tree in robot.layout.trees:
            j = self._free_joint(robot.modules[tree.root].body[tree.entry])
            qa, da = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
            d.qpos[qa:qa + 3], d.qpos[qa + 3:qa + 7] = pose[tree.root]
            d.qvel[da:da + 3], d.qvel[da + 3:da + 6] = vel[tree.root]
        for (mid, j), (q, qd, a, target) in joints.items():
            h = robot.modules[mid]
            d.qpos[h.qpos[j]], d.qvel[h.dof[j]] = q, qd
            d.act[h.actuator[j]], self._targets[h.actuator[j]] = a, target
        self.work = work
        for mid in self.unpowered:
            self._limp(mid)
        if self._metered and old.layout is not None:
            before = {_weld_key(e) for e in old.layout.welds}
            for k, e in enumerate(robot.layout.welds):
                key = _weld_key(e)
                if key not in before or key in pulling:  # new, or still pulling in
                    self._weld_pending[k] = True
                    self._weld_deadline[k] = pulling.get(key, time + mod.LATCH_PULL_IN_S)
        mujoco.mj_forward(m, d)

    def cut_power(self, module: int) -> None:
        """The module loses power: its servos go limp (no force) from now on, also after a
        rebuild. Its joints keep their damping and armature."""
        if module not in self.robot.modules:
            raise ValueError(f"module {module} is not in the scene")
        if self.model is self.robot.model:  # the compiled robot may be shared (cached models)
            self.model = copy.copy(self.model)
        self.unpowered.add(module)
        self._limp(module)

    def _limp(self, module: int) -> None:
        for j in mod.JOINTS:
            a = self.robot.modules[module].actuator[j]
            self.model.actuator_gainprm[a, :] = 0.0
            self.model.actuator_biasprm[a, :] = 0.0

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def control_steps(self) -> int:
        """Physics steps per servo command (module.SERVO_COMMAND_PERIOD, rounded)."""
        return max(1, round(mod.SERVO_COMMAND_PERIOD / self.model.opt.timestep))

    def reset(self) -> None:
        """Back to the assembly's initial pose, targets at the initial joint angles."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.robot.init_qpos
        self.data.act[:] = self.robot.init_act
        self._targets[:] = self.commands()
        self._meter, self.work = None, 0.0
        self.reset_validity()
        mujoco.mj_forward(self.model, self.data)

    def set_joint_angles(self, angles: dict[int, dict[str, float]]) -> None:
        """Put joints at these angles (rad) now, with servo commands and targets there too
        (a start pose, not a motion); velocities unchanged."""
        for m, joints in angles.items():
            h = self.robot.modules[m]
            for j, a in joints.items():
                a = min(max(a, self._lo[h.actuator[j]]), self._hi[h.actuator[j]])
                self.data.qpos[h.qpos[j]] = a
                self._act[h.actuator[j]] = self._targets[h.actuator[j]] = a
        mujoco.mj_forward(self.model, self.data)

    def targets(self) -> np.ndarray:
        """The servos' targets (rad), by actuator index (a copy)."""
        return self._targets.copy()

    def commands(self) -> np.ndarray:
        """The servos' current commanded angles (rad), by actuator index (a copy)."""
        return self._act.copy()

    def set_targets(self, targets: dict[int, dict[str, float]]) -> None:
        """Joint targets in radians per module id, clipped to the joint range; reached at
        most at the servo speed."""
        for m, joints in targets.items():
            h = self.robot.modules[m]
            for j, angle in joints.items():
                a = h.actuator[j]
                self._targets[a] = min(max(angle, self._lo[a]), self._hi[a])

    def clip_targets(self, actuators, angles: np.ndarray) -> np.ndarray:
        """Angles (rad, any leading shape) clipped to these actuators' joint ranges."""
        return np.minimum(np.maximum(angles, self._lo[actuators]), self._hi[actuators])

    @staticmethod
    def index(actuators) -> slice | np.ndarray:
        """Actuator indices in the cheapest form for set_target_array: a slice when they are
        contiguous and increasing, else an array."""
        return _as_index(actuators)

    def set_target_array(self, actuators, angles: np.ndarray, clipped: bool = False) -> None:
        """Joint targets (rad) by actuator index, vectorised; `clipped` says the angles
        already went through clip_targets (the hot path of a precomputed gait)."""
        self._targets[actuators] = angles if clipped else self.clip_targets(actuators, angles)

    def meter_power(self, actuators=None) -> None:
        """Start metering |force * velocity| of these actuators from work = 0 (MuJoCo's
        actuator_force and actuator_velocity, which for a hinge is the joint's velocity);
        without arguments, stop metering (work keeps its value)."""
        if actuators is None:
            self._fold()
            self._meter = None
            return
        self._meter = _as_index(np.sort(np.asarray(actuators, dtype=int)))
        self.work = 0.0

    @property
    def work(self) -> float:
        """J, the mechanical work metered since meter_power() (see the class docstring)."""
        self._fold()
        return self._work

    @work.setter
    def work(self, value: float) -> None:
        self._scales.clear()
        self._work = float(value)

    def _fold(self) -> None:
        """Add the samples kept since the last fold to the work: step keeps each one's
        force and velocity rows (two copies), the products are summed here, in one pass."""
        k = len(self._scales)
        if k:
            acts = self._meter
            power = np.einsum("ki,ki->k", np.abs(self._forces[:k, acts]),
                              np.abs(self._velocities[:k, acts]))
            self._work += float(power @ np.array(self._scales))
            self._scales.clear()

    def step(self, n: int = 1) -> None:
        """Advance n physics steps, each servo command slewing toward its target.

        The slew velocity (target - command) / (n * timestep), clipped to +-SERVO_SPEED, is
        held for the n steps (MuJoCo clamps the command to the joint range).
        """
        if n <= 0:
            return
        # MuJoCo clamps the control to its ctrlrange, +-SERVO_SPEED (ctrllimited actuators)
        np.multiply(np.subtract(self._targets, self._act, out=self._slew), 1.0 / (n * self._dt),
                    out=self._ctrl)
        start = self.data.time
        if not self._metered:
            mujoco.mj_step(self.model, self.data, n)
        else:
            self._step_metered(n)
        if self._meter is not None:
            k = len(self._scales)
            if k == _METER_ROWS:
                self._fold()
                k = 0
            self._forces[k] = self._force
            self._velocities[k] = self._velocity
            self._scales.append(n * self._dt)
        self.check(start)

    def _readings_of(self, sensor: int) -> np.ndarray:
        """A (reading x dim) view of one sensor's history, in MuJoCo's layout for a sensor
        keeping ns readings: a cursor pair, the ns readings' times, then the readings."""
        m = self.model
        ns, dim = int(m.sensor_history[sensor, 0]), int(m.sensor_dim[sensor])
        if ns != len(self._back):
            raise ValueError("every validity sensor must keep one servo period's readings")
        a = int(m.sensor_historyadr[sensor]) + _HISTORY_HEAD + ns
        return self.data.history[a:a + ns * dim].reshape(ns, dim)

    def _bind_history(self, sensors: list[int]) -> None:
        """A (sensor x reading) view of the validity sensors' histories (model.py gives each
        the same number of readings, history_samples; scalars, one block after another) and
        the newest reading's cursor."""
        m = self.model
        ns = int(m.sensor_history[sensors[0], 0])
        self._back = np.arange(ns)  # readings back from the newest
        stride = _HISTORY_HEAD + 2 * ns
        a0 = int(m.sensor_historyadr[sensors[0]])
        if ns < 1 or any(int(m.sensor_history[i, 0]) != ns or int(m.sensor_historyadr[i])
                         != a0 + k * stride for k, i in enumerate(sensors)):
            raise ValueError("the validity sensors must keep one servo period's readings each, "
                             "in one block (model.history_samples)")
        block = self.data.history[a0:a0 + stride * len(sensors)].reshape(len(sensors), stride)
        self._readings = block[:, _HISTORY_HEAD + ns:]
        self._cursor = block[0, 1:2]  # the newest reading's index

    def _bind_weld_history(self, count: int) -> None:
        """(reading x dim) views of each weld's sensors (model.py: the passive face's
        position in the active face's frame, the passive body's orientation in the active
        body's) and the welds' relative orientations."""
        m = self.model
        self._weld_history = []
        for k in range(count):
            ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"{WELD_SENSOR}{k}_{what}")
                   for what in ("gap", "turn")]
            if min(ids) < 0:
                raise ValueError(f"weld {k} has no {WELD_SENSOR} sensors (model.py adds them)")
            self._weld_history.append([self._readings_of(i) for i in ids])
        self._weld_relquat = m.eq_data[:count, 6:10].copy()
        self._eq_active = self.data.eq_active

    def _fold_welds(self, at: np.ndarray | slice) -> None:
        """Fold the welds' readings at history positions `at` into their worst gap and turn.
        The turn is the vector part's norm of MuJoCo's rotational weld residual (the sine
        of half the angle between the bodies' relative orientation q and the weld's
        relpose r): sqrt(1 - w^2), w = q . r its scalar part; counted while every weld is
        active."""
        active = bool(self._eq_active.all())
        gap, turn = self._weld_gap, self._weld_turn
        for k, (offset, relative) in enumerate(self._weld_history):
            if self._weld_pending[k] and self.data.time < self._weld_deadline[k] - 1e-9:
                # still pulling in: counted from the period after its faces first meet
                now = int(self._cursor[0])
                self._weld_pending[k] = not (
                    1000.0 * float(np.linalg.norm(offset[now])) <= mod.MAX_WELD_GAP_MM
                    and _turn_deg(float(weld_turn(relative[now:now + 1],
                                                  self._weld_relquat[k])[0]))
                    <= mod.MAX_WELD_ANGLE_DEG)
                continue
            self._weld_pending[k] = False
            d = offset[at]
            gap[k] = max(gap[k], math.sqrt(float((d * d).sum(axis=1).max())))
            if active:
                turn[k] = max(turn[k], float(weld_turn(relative[at], self._weld_relquat[k]).max()))

    def _step_metered(self, n: int) -> None:
        """n steps, every step's validity readings folded into the worst cases: stretches
        of up to a history's length (a servo period) in one mj_step call, the readings of
        each step read back from the sensors' histories afterwards (welds from their own
        sensors)."""
        m, d, low, back, readings = self.model, self.data, self._low, self._back, self._readings
        ns = len(back)
        while n > 0:
            k = min(n, ns)
            mujoco.mj_step(m, d, k)
            # a full history holds exactly these k steps (worst cases need no order)
            at = slice(None) if k == ns else (int(self._cursor[0]) - back[:k]) % ns
            np.minimum(low, readings[:, at].min(axis=1), out=low)
            if self._weld_history:
                self._fold_welds(at)
            n -= k

    def validity(self) -> Validity:
        """The worst cases over every step since the last reset_validity (or reset), across
        rebuilds (each step's figures are of the state it started from)."""
        if not self._metered:
            return self._validity_before
        def deepest(kind: str) -> float:  # the sensors read negative past the surface
            return max(0.0, -float(self._low[self._vat[kind]].min(initial=0)))

        now = Validity(
            max_floor_penetration_mm=1000.0 * deepest("floor"),
            max_module_penetration_mm=1000.0 * deepest("modules"),
            max_joint_overshoot_deg=math.degrees(deepest("limit")),
            max_weld_gap_mm=1000.0 * float(self._weld_gap.max(initial=0)),
            max_weld_angle_deg=_turn_deg(float(self._weld_turn.max(initial=0))))
        return self._validity_before.worst(now)

    def reset_validity(self) -> None:
        """Start the validity report afresh from now."""
        self._validity_before = Validity()
        if self._metered:
            self._low[:] = 0.0
            self._weld_gap[:] = 0.0
            self._weld_turn[:] = 0.0

    def run(self, seconds: float) -> None:
        self.step(int(round(seconds / self.model.opt.timestep)))

    def check(self, since: float | None = None) -> None:
        """Raise PhysicsDiverged on NaN/Inf state or a MuJoCo instability warning; `since`:
        the time the steps just taken started at (MuJoCo resets the clock with the state)."""
        # MuJoCo checks qpos, qvel and qacc every step and, on NaN/Inf or huge values,
        # resets the state itself, leaving only a warning count: those counts are the test.
        # fast path: one sum each (a NaN or Inf anywhere makes the sum non-finite)
        if math.isfinite(_SUM(self._qpos)) and not _SUM(self._warnings):
            return
        bad = not np.isfinite(self._qpos).all()
        warned = [w.name for w in _INSTABILITY_WARNINGS if self.data.warning[w].number]
        if bad or warned:
            what = "NaN/Inf in state" if bad else "MuJoCo warning " + ", ".join(warned)
            when = (f"at t={self.time:.3f} s" if since is None
                    else f"in the steps from t={since:.3f} s")
            raise PhysicsDiverged(f"simulation diverged {when} ({what})")

    def place_free_module(self, module: int, pose: np.ndarray) -> None:
        """Hold a spare (free) module at a world pose (4x4), e.g. aligned with a port."""
        h = self.robot.modules[module]
        if not h.spare:
            raise ValueError(f"module {module} is docked; only spare modules can be placed")
        adr = self._free_qpos_adr(h.body["body"])
        self.data.qpos[adr : adr + 3] = pose[:3, 3]
        self.data.qpos[adr + 3 : adr + 7] = rotation_to_quat(pose[:3, :3])
        self.data.qvel[self.model.jnt_dofadr[self._free_joint(h.body["body"])] :][:6] = 0
        mujoco.mj_forward(self.model, self.data)

    def tilt(self) -> dict[int, tuple[float, float, float]]:
        """What a tilt sensor (an accelerometer at rest) in each docked module reads: gravity's
        unit direction in the module's frame, the third row of its rotation, negated."""
        return {m: tuple(float(x) for x in -self.data.xmat[self.robot.modules[m].body["body"]][6:])
                for m in self.robot.docked_ids}

    def module_pose(self, module: int) -> np.ndarray:
        """World pose (4x4) of a module's frame (its body segment)."""
        return self.segment_pose(module, "body")

    def segment_states(self) -> dict[tuple[int, str], tuple[np.ndarray, np.ndarray]]:
        """Every segment's world position (3,) and 6-D velocity (6,: angular then linear, at
        its centre of mass, world frame), keyed (module, segment), freshly computed: what a
        rebuild must carry across (tests and scripts/bench_events.py compare them)."""
        mujoco.mj_forward(self.model, self.data)
        v = np.zeros(6)
        out = {}
        for m, h in self.robot.modules.items():
            for seg, b in h.body.items():
                mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, b, v, 0)
                out[m, seg] = (self.data.xpos[b].copy(), v.copy())
        return out

    def segment_pose(self, module: int, segment: str) -> np.ndarray:
        """World pose (4x4) of one segment body of a module ("passive", "body", "active")."""
        b = self.robot.modules[module].body[segment]
        t = np.eye(4)
        t[:3, :3] = self.data.xmat[b].reshape(3, 3)
        t[:3, 3] = self.data.xpos[b]
        return t

    def _free_joint(self, body: int) -> int:
        while body > 0:
            for j in range(self.model.body_jntadr[body],
                           self.model.body_jntadr[body] + self.model.body_jntnum[body]):
                if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                    return j
            body = self.model.body_parentid[body]
        raise ValueError("no free joint above this body")

    def _free_qpos_adr(self, body: int) -> int:
        return int(self.model.jnt_qposadr[self._free_joint(body)])

    def at_rest(self) -> bool:
        """All bodies slower than REST_LINEAR_SPEED and all turning below REST_ANGULAR_SPEED."""
        vel = np.zeros(6)
        for b in range(1, self.model.nbody):
            mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
            if np.linalg.norm(vel[3:]) > REST_LINEAR_SPEED or np.linalg.norm(vel[:3]) > (
                REST_ANGULAR_SPEED
            ):
                return False
        return True

    def settle(self, max_seconds: float = 2.0, check_every: float = 0.1) -> float:
        """Step until at rest (or max_seconds); returns the simulated time it took."""
        start = self.time
        while self.time - start < max_seconds:
            self.run(check_every)
            if self.at_rest():
                break
        return self.time - start

    def max_interpenetration(self) -> float:
        """Deepest penetration between geoms of two different modules, m (0 if none)."""
        if self.data.ncon == 0:
            return 0.0
        c = self.data.contact
        owners = self._geom_module[c.geom]
        mine = np.abs(owners[:, 0] - owners[:, 1]) > 0  # NaN (not a module's geom): False
        return -float(c.dist[mine].min()) if mine.any() else 0.0

    def box_corners(self, modules: list[int] | None = None) -> np.ndarray:
        """World corners of the collision boxes of these modules (default all), (k, 8, 3)."""
        ids = self.robot.modules if modules is None else modules
        geoms = [g for m in ids for g in self.robot.modules[m].geom.values()]
        return np.array([box_corners(self.data.geom_xpos[g],
                                     self.data.geom_xmat[g].reshape(3, 3), self.model.geom_size[g])
                         for g in geoms])

    def lowest_point(self) -> float:
        """Lowest z of any collision box corner, m."""
        return float(self.box_corners()[..., 2].min())

    def com(self, modules: list[int] | None = None) -> np.ndarray:
        """Centre of mass of the given modules (default: the docked robot), world frame."""
        if modules is None:
            return self._com_mass @ self._xipos[self._com_bodies] / self._com_total
        bodies = [b for m in modules for b in self.robot.modules[m].body.values()]
        mass = self.model.body_mass[bodies]
        return mass @ self._xipos[bodies] / mass.sum()
