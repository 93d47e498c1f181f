"""The physical side of a run in which the shape changes: the simulated robot, its IR layer,
its latches and power, and the module firmware they feed.

It is the one place outside the physics and the firmware that touches the simulator's truth
(the layout of docks, latch and power state): an event acts on the physics here, and the
firmware hears of it here, through each module's IR links and latch sensor. The run's control
(the host's reactions, the guided dock) asks the World only what modules can sense: IR
strengths, its own latch's switch, its joints' angles, and what the firmware reports to the
host.
"""

from __future__ import annotations

from conro_mj.physics import latches
from conro_mj.physics.ir import IRSensor
from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.runs import pipeline

__all__ = ["World"]

IR_PERIOD_S = mod.IR_UPDATE_PERIOD


class World:
    """A scenario's robot built and settled, with its firmware on the same clock.

    Args:
      assembly, seed, friction: the scene, the start perturbation, the floor (pipeline.sense).
      loss: the firmware's message loss rate; `trace` keeps every frame it sends.
    """

    def __init__(self, assembly, seed, friction, loss: float = 0.0, trace: bool = False):
        from conro_mj.sense.watch import Watch

        sensed = pipeline.sense(assembly, pipeline.SETTLE_S, seed, friction)
        self.sim: Sim = sensed.sim
        self.sim.reset_validity()  # the report covers the run, from the end of settling
        self.ir = IRSensor(self.sim.robot, unpowered=self.sim.unpowered)
        self.links = self.ir.links(self.sim.data)
        robot = self.sim.robot
        powered = robot.docked_ids + [m for m, h in robot.modules.items() if h.spare]
        self.watch = Watch(self.links, powered, latches.latched(robot), loss=loss, seed=seed,
                           incremental=True)
        if trace:
            self.watch.net.trace = []
        self._next_ir = IR_PERIOD_S

    # --- events on the physics ----------------------------------------------------------
    def undock(self, module: int) -> None:
        """Open the module's latch (LatchError if it holds no dock)."""
        latches.open_latch(self.sim, module)
        self._changed()

    def kill(self, module: int, at: float) -> None:
        """Cut the module's power: servos limp, IR dark, firmware silent from `at`."""
        self.sim.cut_power(module)
        self.watch.kill(module, at)
        self._changed()

    def latch(self, active: int, passive: int, port: int) -> None:
        """Close the active module's latch on (passive, port) if the latch can close there
        (LatchError says why not)."""
        latches.close_latch(self.sim, active, passive, port, self.ir)
        self._changed()

    def _changed(self) -> None:
        """A physical change: a new scene for the IR layer, the latch sensors to the firmware."""
        self.ir = IRSensor(self.sim.robot, unpowered=self.sim.unpowered)
        self.watch.set_latched(latches.latched(self.sim.robot))

    # --- what the modules sense ---------------------------------------------------------
    def sense(self, t: float, ahead: float | None):
        """The IR snapshot to the firmware when one is due, the firmware run to `t` (and on to
        `ahead`, a promise that nothing changes before it); the discoveries finished."""
        if t + 1e-9 >= self._next_ir:
            self.links = self.ir.links(self.sim.data)
            self.watch.set_links(self.links)
            self._next_ir += IR_PERIOD_S
        return self.watch.advance(t, ahead)

    @property
    def next_ir(self) -> float:
        """When the next IR snapshot is due (run time)."""
        return self._next_ir

    def reports_since(self, t: float) -> list:
        """The change reports that reached the host at or after `t` (watch.Report)."""
        return [r for r in self.watch.reports if r.time_s >= t - 1e-9]

    def ir_reader(self, active: int, passive: int, port: int):
        """The docking module's port-1 receiver on the target's port (docking.ir_reader)."""
        from conro_mj.control import docking

        return docking.ir_reader(self.ir, self.sim, active, passive, port)

    def heard(self, active: int, passive: int, port: int) -> float:
        """What the active face's receiver hears of (passive, port)'s emitter now."""
        return self.ir.strength(self.sim.data, (active, mod.ACTIVE_PORT), (passive, port))

    def joint_angles(self, modules) -> dict[int, tuple[float, float]]:
        """(yaw, pitch) rad of each of `modules` as its servo potentiometers report them; a
        module without power reports nothing (it is left out)."""
        from conro_mj.control import docking

        powered = [m for m in modules
                   if m in self.sim.robot.modules and m not in self.sim.unpowered]
        return docking.angle_reader(self.sim, powered)()

    def latch_sensor(self, module: int) -> bool:
        """What the module's own latch sensor reads (closed: True), as its firmware has it;
        False for a module the firmware does not run on (not powered at the start)."""
        fw = self.watch.net.modules.get(module)
        return fw is not None and fw.latched()

    def heard_by(self, active: int) -> float:
        """What the active face's receiver reads in all: the sum over every emitter it hears
        (a receiver cannot tell whose light it is)."""
        return sum(self.ir.strengths(self.sim.data).get((active, mod.ACTIVE_PORT), {}).values())

    def _passive_across(self, active: int) -> tuple[int, int] | None:
        """The passive face (module, port) the active face's IR pair links to, or None."""
        far = self.ir.links(self.sim.data).across(active, mod.ACTIVE_PORT)
        return far if far is not None and far[1] in mod.PASSIVE_PORTS else None

    def latch_switch(self, active: int) -> bool:
        """The active connector's latch switch with no target named: the face its IR pair
        links to is a passive one, within the latch's tolerance (latch_can_close)."""
        far = self._passive_across(active)
        return far is not None and self.latch_can_close(active, *far)

    def merge_body(self, arm, seed: int = 0, tick=None):
        """A merge dock's senses and servos (control.merge_dock.Body): the arm's
        potentiometers, the reference module's attitude sensor (physics.imu), the active
        face's receiver, servo targets, a servo period (`tick()`, else the physics alone)
        that ends True when the latch switch closes, and the IR link's far end (the
        module and port the IR layer links the face to now: what the link's handshake
        would name)."""
        from conro_mj.control import docking, merge_dock
        from conro_mj.physics.imu import Imu

        sim, imu = self.sim, Imu(self.sim, [arm.reference], seed=seed)

        def step() -> bool:
            if tick is None:
                sim.step(sim.control_steps)
            else:
                tick()
            return self.latch_switch(arm.active)

        return merge_dock.Body(
            angles=docking.angle_reader(sim, list(arm.config.modules)),
            attitude=lambda: imu.read()[2][0], heard=lambda: self.heard_by(arm.active),
            set_targets=lambda t: sim.set_targets(docking.by_module(t)),
            step=step,
            across=lambda: self.ir.links(sim.data).across(arm.active, mod.ACTIVE_PORT))

    def latch_found(self, active: int) -> None:
        """Close the active module's latch on the passive face its IR pair links to (its
        latch switch closed there); LatchError when there is none."""
        far = self._passive_across(active)
        if far is None:
            raise latches.LatchError(f"module {active}'s active face faces no passive face")
        self.latch(active, *far)

    def latch_can_close(self, active: int, passive: int, port: int) -> bool:
        """The active connector's latch switch: its faces within the latch's tolerance and
        their IR pair linked (module.LATCH_CENTRE_TOL, LATCH_ANGLE_TOL_DEG; an ASSUMPTION of
        a sensor on the latch pins)."""
        return latches.latch_tolerance(self.sim, active, passive, port, self.ir)[0]
