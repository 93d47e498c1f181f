"""Docking onto a module of another robot: located by IR, reached by the chain's kinematics.

The host knows its own robot (discovery, the joints' reported angles) but nothing of the
other one: no chain of docks joins the two, so `aim` cannot place the target. This
controller locates it instead (`locate.fit`: the strength model fitted to scans of the
active face's receiver) and moves the face onto it by the kinematics of its own chain.

Two things the floor does to a light chain shape the method (measured on
scripts/bench_merge_dock.py): moving the three joints nearest the face slides and turns
the modules behind them (the arm's base by up to 6 mm and 5 degrees in one scan), so the
readings are placed in a level frame carried by the module at the chain's far end, which
barely slides, turned by its own attitude sensor (module.py, "Inertial sensor"); and the
joints between that module and the arm sag under the arm's load, so each move is corrected
by where the face then is in that frame (re-read, re-aimed) until it settles.

The controller sees only a `Body`: the potentiometers, the far module's attitude, the
active face's receiver and the latch's yes/no; it writes only the joint targets.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from conro_mj.control import locate
from conro_mj.control.aim import ANGLE_WEIGHT_M, STAY_WEIGHT_M
from conro_mj.robot import geometry
from conro_mj.robot import module as mod
from conro_mj.robot.configuration import Configuration

__all__ = [
    "FACE_TO_FACE", "Arm", "Body", "Controller", "Latched", "MergeDockResult", "arm_of",
    "draw_back", "merge_dock",
]

Joint = tuple[int, str]
Angles = dict[int, tuple[float, float]]
# the active face's frame when docked, in the passive face's frame (every passive face
# alike, belly-down): turned half round about the face's up axis
FACE_TO_FACE = geometry.transform(geometry.rot_z(math.pi))


@dataclass(frozen=True)
class Arm:
    """The host's chain that carries the free active face: `joints` move it (the yaws of
    the active module and the next ones back), `reference` is the module at the far end
    whose attitude carries the frame the readings are placed in."""

    config: Configuration
    active: int
    joints: tuple[Joint, ...]
    reference: int


def arm_of(config: Configuration, active: int, moved: int = mod.MERGE_ARM_MODULES) -> Arm:
    """The arm of `active`'s free face in a discovered configuration: the yaws of `active`
    and of the `moved` - 1 modules behind it towards the module furthest from it (the
    reference). ValueError when the robot has fewer than `moved` + 1 modules in a chain
    from `active`."""
    import networkx as nx

    from conro_mj.topology.graphs import connectivity_graph

    if active not in config.modules:
        raise ValueError(f"module {active} is not in the host's configuration")
    if any((active, mod.ACTIVE_PORT) in ((c.a, c.port_a), (c.b, c.port_b))
           for c in config.connections):
        raise ValueError(f"module {active}'s active face is docked already")
    g = connectivity_graph(config)
    far = nx.single_source_shortest_path(g, active)
    reference = max(far, key=lambda m: (len(far[m]), -m))
    path = far[reference]
    if len(path) < moved + 1:
        raise ValueError(f"module {active} has {len(path) - 1} modules behind it; a merge "
                         f"dock moves {moved} joints and needs a module beyond them")
    return Arm(config, active, tuple((m, "yaw") for m in path[:moved]), reference)


@dataclass
class Body:
    """What the controller can sense and do: the joints' reported angles, the reference
    module's attitude (module frame to a level frame), the summed strength the active
    face's receiver reads, servo targets, one servo period of time (True when the latch
    closed in it), and whom the face's IR link reaches."""

    angles: Callable[[], Angles]
    attitude: Callable[[], np.ndarray]
    heard: Callable[[], float]
    set_targets: Callable[[dict[Joint, float]], None]
    step: Callable[[], bool]
    # the module and port the face's IR pair links to, as the link's handshake tells (within
    # IR_RANGE), or None
    across: Callable[[], tuple[int, int] | None] = lambda: None


@dataclass
class MergeDockResult:
    """How a merge dock ended: latched or not, after how many simulated seconds, the fixes
    it located the module by (one per stage), how many readings it took, and why."""

    latched: bool
    seconds: float
    fixes: list[locate.Fix] = field(default_factory=list)
    readings: int = 0
    reason: str = ""


class Latched(Exception):
    """The latch closed: the dock is done, wherever the controller was in its stages."""


class Controller:
    """The arm moved through a Body, the readings it took and the servo periods it used."""

    def __init__(self, arm: Arm, body: Body, timeout_s: float):
        self.arm, self.body = arm, body
        self.periods = 0
        self.limit = round(timeout_s / mod.SERVO_COMMAND_PERIOD)
        self.commanded: dict[Joint, float] = {}
        self.faces: list[np.ndarray] = []
        self.readings: list[float] = []

    def face(self, angles: Angles | None = None, level: np.ndarray | None = None
             ) -> np.ndarray:
        """The active face's frame in the level frame at the reference module (`level`: the
        reference module's attitude as a 4x4, read now if None)."""
        angles = self.body.angles() if angles is None else angles
        level = geometry.transform(self.body.attitude()) if level is None else level
        poses, _ = geometry.module_poses(self.arm.config, angles, root=self.arm.reference)
        a = self.arm.active
        # multiplied left to right, as the bench's figures were measured: port_face_pose
        # groups the product otherwise, and a last-bit change alters a dock's course
        return (level @ poses[a] @ geometry.segment_pose("active", *angles.get(a, (0.0, 0.0)))
                @ geometry.face_pose(mod.ACTIVE_PORT))

    def solve(self, want: np.ndarray, guess: np.ndarray | None = None) -> dict[Joint, float]:
        """Joint targets that bring the face to `want` (level frame), the others held; of the
        solutions, the one nearest the reported angles, searched from `guess` if given."""
        from scipy.optimize import least_squares
        from scipy.spatial.transform import Rotation

        now = self.body.angles()
        level = geometry.transform(self.body.attitude())
        joints = self.arm.joints
        x0 = np.array([now[m][0] for m, _ in joints])
        first = x0 if guess is None else guess
        lo, hi = np.radians(mod.YAW_RANGE_DEG)
        inv_want = np.linalg.inv(want)

        def residual(x):
            angles = dict(now)
            for (m, _), v in zip(joints, x, strict=True):
                angles[m] = (float(v), angles[m][1])
            rel = inv_want @ self.face(angles, level)
            turn = Rotation.from_matrix(rel[:3, :3]).as_rotvec()
            return np.concatenate([rel[:3, 3], ANGLE_WEIGHT_M * turn,
                                   STAY_WEIGHT_M * (x - x0)])

        best = least_squares(residual, np.clip(first, lo, hi), bounds=(lo, hi), x_scale=0.1)
        return {j: float(v) for j, v in zip(joints, best.x, strict=True)}

    def result(self, latched: bool, fixes: list[locate.Fix], reason: str) -> MergeDockResult:
        return MergeDockResult(latched, self.periods * mod.SERVO_COMMAND_PERIOD, fixes,
                               len(self.readings), reason)

    def wait(self, periods: int) -> None:
        for _ in range(periods):
            self.periods += 1
            if self.body.step():
                raise Latched
            if self.periods >= self.limit:
                raise TimeoutError

    def move(self, want: np.ndarray, ramp_s: float = mod.MERGE_RAMP_S,
             hold_s: float = mod.MERGE_HOLD_S, guess: np.ndarray | None = None) -> None:
        """Ramp the joints to the targets that bring the face to `want`, then hold."""
        targets = self.solve(want, guess)
        now = self.body.angles()
        start = {j: self.commanded.get(j, now[j[0]][0]) for j in targets}
        n = max(1, round(ramp_s / mod.SERVO_COMMAND_PERIOD))
        for i in range(1, n + 1):
            f = 0.5 - 0.5 * math.cos(math.pi * i / n)  # a cosine ramp: no jerk on the chain
            self.body.set_targets({j: start[j] + f * (v - start[j]) for j, v in targets.items()})
            self.wait(1)
        self.commanded.update(targets)
        self.wait(max(1, round(hold_s / mod.SERVO_COMMAND_PERIOD)))

    def reach(self, want: np.ndarray, rounds: int = mod.MERGE_CORRECTIONS) -> np.ndarray:
        """Move to `want`, then re-aim by where the face went, `rounds` times: the command
        that put the face there (level frame)."""
        command = want
        self.move(command, hold_s=mod.MERGE_REACH_HOLD_S)
        for _ in range(rounds):
            command = command @ (np.linalg.inv(self.face()) @ want)
            self.move(command, hold_s=mod.MERGE_REACH_HOLD_S)
        return command

    def scan(self, centre: np.ndarray, sideways_m: float, turn_deg: float, points: int) -> None:
        """Readings at a grid of face poses about `centre`: offsets along the face's width
        by turns about its up axis."""
        for y in np.linspace(-sideways_m, sideways_m, points):
            for t in np.radians(np.linspace(-turn_deg, turn_deg, points)):
                self.move(centre @ geometry.transform(geometry.rot_z(t), [0.0, y, 0.0]))
                self.faces.append(self.face())
                self.readings.append(self.body.heard())


def draw_back(arm: Arm, body: Body) -> bool:
    """Bend the arm so that its face sits MERGE_RETRACT_M behind where it was: a straight
    chain cannot push its face forwards, a bent one can (the pose a merge dock starts
    from). Of the two mirror-image bends, the one near MERGE_BEND_DEG. True if the latch
    closed on the way (something lay behind the face)."""
    c = Controller(arm, body, mod.MERGE_TIMEOUT_S)
    bend = mod.MERGE_BEND_DEG
    try:
        c.move(c.face() @ geometry.transform(None, [-mod.MERGE_RETRACT_M, 0.0, 0.0]),
               ramp_s=mod.MERGE_RETRACT_S, hold_s=mod.MERGE_RETRACT_S / 2,
               guess=np.radians(bend) if len(arm.joints) == len(bend) else None)
    except Latched:
        return True
    return False


def merge_dock(arm: Arm, body: Body, timeout_s: float = mod.MERGE_TIMEOUT_S) -> MergeDockResult:
    """Dock `arm`'s active face, drawn back (`draw_back`), onto the face of a free module
    lying 1.5-3.5 cm ahead of it: locate the module from a scan, then in stages nearer,
    each stage re-scanned and the module located again from the newest readings, then
    press and sweep the face through the latch's tolerance."""
    c = Controller(arm, body, timeout_s)
    fixes: list[locate.Fix] = []
    try:
        home = c.face()
        c.scan(home, *mod.MERGE_FIRST_SCAN)
        if not any(r > 0 for r in c.readings):
            return c.result(False, fixes, "nothing heard ahead of the face")
        ahead = home @ geometry.transform(None, [mod.MERGE_LOOK_AHEAD_M, 0.0, 0.0])
        centre, prior, command = ahead[:2, 3], None, None
        for stage, (span, step, standoff, scan) in enumerate(mod.MERGE_STAGES):
            keep = slice(None) if stage == 0 else slice(-mod.MERGE_KEEP_READINGS, None)
            fix = locate.fit(c.faces[keep], c.readings[keep], centre, span, step,
                             prior=prior)
            fixes.append(fix)
            centre, prior = (fix.x, fix.y), fix.heading if prior is None else prior
            dock = locate.facing_face(fix, c.face()) @ FACE_TO_FACE
            standing = dock @ geometry.transform(None, [-standoff, 0.0, 0.0])
            if scan is None:  # the last stage: press from here
                command = c.reach(standing, mod.MERGE_CORRECTIONS + 2)
                break
            c.reach(standing)
            c.scan(standing, *scan)
        if command is None:
            raise ValueError("module.MERGE_STAGES must end with a stage that presses (scan None)")
        press = mod.MERGE_PRESS_M
        for k in range(1, 11):
            c.move(command @ geometry.transform(None, [press * k / 10, 0.0, 0.0]), 0.05, 0.02)
        c.move(command @ geometry.transform(None, [press, 0.0, 0.0]), hold_s=0.3)
        for y, t in mod.MERGE_WIGGLE:
            c.move(command @ geometry.transform(geometry.rot_z(math.radians(t)),
                                                [press, y, 0.0]), 0.1, 0.1)
        reason = "pressed and swept without the latch closing"
        far = body.across()
        if far is None:
            reason += ": no IR link at the face"
        elif far[1] not in mod.PASSIVE_PORTS:
            reason += f": its IR pair links to module {far[0]}'s port {far[1]}, an active face"
    except Latched:
        return c.result(True, fixes, "latched")
    except TimeoutError:
        reason = f"no latch in {timeout_s:.0f} s"
    return c.result(False, fixes, reason)
