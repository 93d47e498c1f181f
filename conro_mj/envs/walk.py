"""A Gymnasium environment: any Conro configuration, driven joint by joint at the servos' 50 Hz.

The robot is built, settled, discovered and identified once, as the main command does; the
agent then sees what the modules sense (joint angles and speeds from the servos, and each
port's IR link bit, refreshed at the IR layer's 5 Hz) and sends joint targets. The reward is
the centre of mass's speed along the identified gait's heading less an energy cost; an
episode ends when the robot tips (gait.TIPPED_DEG) or its physics diverges, and is truncated
after `seconds`; its last step's info carries the run's physical-validity report.
Observation and action order: the modules in discovery order, yaw then pitch.
"""

from __future__ import annotations

import math
import os
import sys

import gymnasium as gym
import mujoco
import numpy as np

from conro_mj.control import catalog as cat
from conro_mj.control.gait import CONTROL_PERIOD, TIPPED_DEG, heading_vector, tilt_deg
from conro_mj.errors import InputError
from conro_mj.physics.ir import IRSensor
from conro_mj.physics.sim import PhysicsDiverged, Sim
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Assembly
from conro_mj.runs import pipeline

__all__ = ["ENERGY_WEIGHT", "WalkEnv", "resolve_robot"]

ENERGY_WEIGHT = 0.005  # reward lost per watt of mechanical power (m/s per W): a choice; the
# catalog gaits move 0.07-0.27 m/s on 0.9-8 W (docs/catalog.md), so speed dominates
_IR_EVERY = max(1, round(mod.IR_UPDATE_PERIOD / CONTROL_PERIOD))  # control steps per snapshot


def resolve_robot(robot: str | Assembly, catalog=None) -> Assembly:
    """A catalog entry's name, a builder's name (shapes.BUILDERS), an assembly file, or an
    Assembly itself."""
    if isinstance(robot, Assembly):
        return robot
    catalog = cat.load_catalog() if catalog is None else catalog
    entry = next((e for e in catalog if e.name == robot), None)
    if entry is not None:
        return entry.data.assembly
    made = shapes.builder_or_file(robot)
    if made is not None:
        return made
    raise InputError(f"{robot!r} is neither a catalog robot, a builder "
                     f"({', '.join(shapes.BUILDERS)}) nor an assembly file")


class WalkEnv(gym.Env):
    """`gymnasium.make("conro_mj/Walk-v0", robot="quadruped")`.

    Args:
      robot: see resolve_robot.
      seconds: simulated seconds per episode (truncation).
      friction: the floor's sliding friction (None: module.FLOOR_FRICTION).
      energy_weight: reward lost per watt of mechanical power.
      render_mode: "rgb_array" (frames of width x height) or "human" (MuJoCo's viewer).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": round(1 / CONTROL_PERIOD)}

    def __init__(self, robot: str | Assembly = "quadruped", seconds: float = 20.0,
                 friction: float | None = None, energy_weight: float = ENERGY_WEIGHT,
                 render_mode: str | None = None, width: int = 480, height: int = 360):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InputError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        if render_mode == "human" and sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise InputError("render_mode 'human' opens MuJoCo's viewer, which needs a display "
                             "(none here: use 'rgb_array')")
        if not (math.isfinite(seconds) and seconds > 0):
            raise InputError(f"an episode needs seconds > 0, got {seconds}")
        self.render_mode, self.seconds, self.energy_weight = render_mode, seconds, energy_weight
        self._size = (height, width)
        assembly = resolve_robot(robot)
        sensed = pipeline.sense(assembly, friction=friction)
        found = pipeline.discover_links(sensed)
        who = pipeline.identify(found)
        chosen = pipeline.choose_gait(found, who)
        if chosen is None or not found.configuration().modules:
            raise InputError("nothing to drive: discovery found no robot on the host cable")
        self.gait, self.mapping, self.gait_source = chosen
        self.identified = who.match
        self.sim = sensed.sim
        self.modules = [m for m in found.order if m in self.mapping]  # discovery order
        h = [self.sim.robot.modules[m] for m in self.modules]
        self._qpos = np.array([x.qpos[j] for x in h for j in mod.JOINTS])
        self._qvel = np.array([x.dof[j] for x in h for j in mod.JOINTS])
        self._acts = np.array([x.actuator[j] for x in h for j in mod.JOINTS])
        self._bodies = np.array([x.body["body"] for x in h])
        self._ports = [(m, p) for m in self.modules for p in mod.PORTS]
        self._ref = next(m for m, r in self.mapping.items() if r == self.gait.heading_role)
        self._steps = self.sim.control_steps
        n = len(self.modules)
        lo, hi = self.sim.model.actuator_actrange[self._acts].T  # the joint ranges
        self.action_space = gym.spaces.Box(lo, hi, dtype=np.float64)
        speed = mod.SERVO_SPEED * 4  # a joint driven past the servo's slew by the floor
        low = np.concatenate([lo - 0.2, np.full(2 * n, -speed), np.zeros(4 * n)])
        high = np.concatenate([hi + 0.2, np.full(2 * n, speed), np.ones(4 * n)])
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float64)
        self._ir = IRSensor(self.sim.robot, unpowered=self.sim.unpowered)
        self._low, self._high = lo, hi
        self._dt = self._steps * self.sim.model.opt.timestep
        bodies = np.array(sorted(b for x in h for b in x.body.values()))
        # mass fractions over every body (0 off the driven modules): one product, no gather
        self._com_weight = np.zeros(self.sim.model.nbody)
        self._com_weight[bodies] = self.sim.model.body_mass[bodies]
        self._com_weight /= self._com_weight.sum()
        self._obs_buf = np.empty(self.observation_space.shape)
        # the same indices as slices where they are contiguous (views, not copies)
        self._qpos_i, self._qvel_i, self._acts_i, self._bodies_i = (
            Sim.index(i) for i in (self._qpos, self._qvel, self._acts, self._bodies))
        self._bits = np.zeros(4 * n)
        self._views()
        self._renderer = self._viewer = None
        self._k, self._t0 = 0, self.sim.time
        self._com = self._com0 = self._centre()
        self._heading = np.zeros(3)

    def _views(self) -> None:
        """Numpy views of the MjData buffers every step reads (each attribute access would
        make a new one)."""
        d = self.sim.data
        self._xipos, self._xmat, self._d_qpos, self._d_qvel = d.xipos, d.xmat, d.qpos, d.qvel
        self._force, self._velocity = d.actuator_force, d.actuator_velocity

    def _centre(self) -> np.ndarray:
        """The driven modules' centre of mass."""
        return self._com_weight @ self._xipos

    # --- the loop -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """The assembly's start pose, moved by a seeded jitter as `--seed` does, settled."""
        super().reset(seed=seed)
        sim = self.sim
        sim.reset()
        pipeline.perturb_start(sim, int(self.np_random.integers(2**31)))
        sim.settle(pipeline.SETTLE_S)
        sim.reset_validity()
        self._views()
        self._heading = heading_vector(sim, self._ref, self.gait.heading_deg, self.gait.rolls)
        self._com = self._com0 = self._centre()
        self._t0, self._k = sim.time, 0
        self._bits = self._ir_bits()
        return self._obs(), self._info(0.0, 0.0)

    def step(self, action):
        sim = self.sim
        a = np.asarray(action, dtype=float)
        if a.shape != self._low.shape:
            raise ValueError(f"an action is {self._low.shape[0]} joint targets (yaw, pitch per "
                             f"module), got shape {a.shape}")
        a = np.minimum(np.maximum(a, self._low), self._high)
        sim.set_target_array(self._acts_i, a, clipped=True)
        try:
            sim.step(self._steps)
        except PhysicsDiverged as err:
            info = self._info(0.0, 0.0) | {"diverged": str(err)}
            return self._obs(safe=True), -1.0, True, False, info
        self._k += 1
        if self._k % _IR_EVERY == 0:
            self._bits = self._ir_bits()
        com = self._centre()
        speed = float((com - self._com) @ self._heading) / self._dt
        self._com = com
        acts = self._acts_i
        power = float(np.abs(self._force[acts] * self._velocity[acts]).sum())
        reward = speed - self.energy_weight * power
        terminated = self._tipped()
        truncated = sim.time - self._t0 >= self.seconds - 1e-9
        info = self._info(speed, power)
        if terminated or truncated:  # the episode's validity report (README, docs/physics.md)
            info |= sim.validity().to_json()
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, truncated, info

    # --- what the agent gets ------------------------------------------------------------
    def _ir_bits(self) -> np.ndarray:
        links = self._ir.links(self.sim.data)
        return np.array([links.across(*p) is not None for p in self._ports], dtype=float)

    def _obs(self, safe: bool = False) -> np.ndarray:
        n = len(self._qpos)
        out = self._obs_buf
        out[:n] = self._d_qpos[self._qpos_i]
        out[n:2 * n] = self._d_qvel[self._qvel_i]
        out[2 * n:] = self._bits
        if safe:  # a diverged state: NaN is not an observation
            np.nan_to_num(out, copy=False)
        box = self.observation_space
        return np.clip(out, box.low, box.high)  # a new array: the agent may keep it

    def _tipped(self) -> bool:
        return tilt_deg(self._xmat[self._bodies_i], self.gait.rolls) > TIPPED_DEG

    def _info(self, speed: float, power: float) -> dict:
        moved = self._com - self._com0
        return {"time_s": self.sim.time - self._t0, "speed_mps": speed, "power_w": power,
                "distance_m": float(moved @ self._heading), "identified": self.identified,
                "gait_source": self.gait_source}

    # --- pictures -----------------------------------------------------------------------
    def render(self):
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                from conro_mj.runs.record_video import fit_offscreen, framing

                h, w = self._size
                fit_offscreen(self.sim.model, w, h)
                self._renderer = mujoco.Renderer(self.sim.model, h, w)
                self._camera = mujoco.MjvCamera()
                self._camera.azimuth, self._camera.elevation = 135.0, -25.0
                self._camera.distance = framing(self.sim, 135.0, -25.0, w / h)[1]
            self._camera.lookat[:] = self.sim.com(self.modules)
            self._renderer.update_scene(self.sim.data, self._camera)
            return self._renderer.render()
        if self.render_mode == "human":
            if self._viewer is None:
                from mujoco import viewer

                self._viewer = viewer.launch_passive(self.sim.model, self.sim.data)
            self._viewer.sync()
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
