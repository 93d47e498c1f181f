"""Bringing a free module within the merge dock's reach: crawl face first, listen, locate, steer.

The host's chain crawls with its own gait, played the way that carries the free active face
forwards (the gait's declared heading against the face's direction, from the chain's
kinematics), its arm held in the merge dock's bend (merge_dock.draw_back), its line of
travel held by the yaws behind the arm against the far module's attitude sensor. The
search: the face turned through a fan every few centimetres, and listening while it
crawls. Heard: the chain stops, scans and locates the module (locate.fit); within the
dock's reach it hands over (merge_dock.merge_dock); in line it crawls on; otherwise it
steers the arm's base for where it must stand, and locates the module again.

The controller sees the same `merge_dock.Body` as the dock (potentiometers, the far
module's attitude, the face's receiver) and writes joint targets; it extends the dock's
own controller (its moves, scans and time-outs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from conro_mj.control import locate
from conro_mj.control.gait import Gait, reversed_gait
from conro_mj.control.merge_dock import FACE_TO_FACE, Arm, Body, Controller, Latched
from conro_mj.robot import geometry
from conro_mj.robot import module as mod

__all__ = ["ApproachResult", "Crawl", "Crawler", "approach", "crawl_of"]


@dataclass(frozen=True)
class Crawl:
    """How the chain crawls face first: the gait (already played the way that carries the
    face forwards) and its role mapping, the modules whose yaws steer it, and the sign of
    the yaw bias that turns the face to its left."""

    gait: Gait
    mapping: dict[int, str]
    steer: tuple[int, ...]
    left: float
    along: tuple[int, tuple[float, float, float]]  # the arm's base and the way it crawls


@dataclass
class ApproachResult:
    """How an approach ended: `ready` when the module lies within the dock's reach (or the
    latch closed on the way: `latched`), the simulated seconds, the fixes, and why not."""

    ready: bool
    seconds: float
    fixes: list[locate.Fix] = field(default_factory=list)
    latched: bool = False
    reason: str = ""


def _heading(pose: np.ndarray) -> float:
    return math.atan2(pose[1, 0], pose[0, 0])


def crawl_of(arm: Arm, gait: Gait, mapping: dict[int, str], angles) -> Crawl:
    """The crawl of `arm`'s chain by `gait` (its roles on `mapping`), judged on the pose it
    will crawl in (`angles` with the arm in MERGE_BEND_DEG): reversed when its declared
    heading runs away from the face; steered by every yaw of the mapping off the arm.
    ValueError when the gait has no heading, the face does not point along its line of
    travel (within APPROACH_LINE_DEG), or no yaw off the arm turns the face."""
    c = Controller(arm, None, 1.0)
    level = np.eye(4)
    angles = dict(angles)
    if len(arm.joints) == len(mod.MERGE_BEND_DEG):
        for (m, _), v in zip(arm.joints, mod.MERGE_BEND_DEG, strict=True):
            angles[m] = (math.radians(v), angles.get(m, (0.0, 0.0))[1])
    poses, _ = geometry.module_poses(arm.config, angles, root=arm.reference)
    ref = next((m for m, r in mapping.items() if r == gait.heading_role), None)
    if ref is None or gait.rolls:
        raise ValueError("the host's gait has no heading to crawl along")
    heading = np.array(
        [math.cos(math.radians(gait.heading_deg)), math.sin(math.radians(gait.heading_deg)), 0.0]
    )
    travel = poses[ref][:3, :3] @ heading
    face = c.face(angles, level)[:3, 0]
    cos = float(travel[:2] @ face[:2] / (np.linalg.norm(travel[:2]) * np.linalg.norm(face[:2])))
    if abs(cos) < math.cos(math.radians(mod.APPROACH_LINE_DEG)):
        raise ValueError(
            f"module {arm.active}'s free face points "
            f"{math.degrees(math.acos(abs(cos))):.0f} deg off the line the host's "
            "gait travels along: the robot cannot crawl face first"
        )
    arm_modules = {m for m, _ in arm.joints}
    steer = tuple(sorted(m for m in mapping if m not in arm_modules))
    if not steer:
        raise ValueError("no yaw is left off the arm to steer the crawl")
    bent = {m: (a[0] + (0.1 if m in steer else 0.0), a[1]) for m, a in angles.items()}
    turn = (_heading(c.face(bent, level)) - _heading(c.face(angles, level)) + math.pi) % (
        2 * math.pi) - math.pi
    if abs(turn) < 0.01:  # the yaws off the arm move legs, not the line the face is on
        raise ValueError(f"no yaw off module {arm.active}'s arm turns its face: the crawl "
                         "cannot be steered")
    # the way it crawls, in the frame of the arm's base with its own yaw at zero (its
    # passive connector's: the front of what crawls, whatever the arm's bend)
    base = arm.joints[-1][0]
    along = _base_frame(arm, angles)[:3, :3].T @ (travel if cos > 0 else -travel)
    return Crawl(
        gait if cos > 0 else reversed_gait(gait),
        dict(mapping),
        steer,
        1.0 if turn > 0 else -1.0,
        (base, tuple(float(v) for v in along)),
    )


def _base_frame(arm: Arm, angles) -> np.ndarray:
    """The arm's base module's frame, its own yaw taken as zero, in the reference's frame."""
    straight = dict(angles)
    for m, _ in arm.joints:
        straight[m] = (0.0, straight.get(m, (0.0, 0.0))[1])
    poses, _ = geometry.module_poses(arm.config, straight, root=arm.reference)
    return poses[arm.joints[-1][0]]


def _same_face(fix: locate.Fix, face: np.ndarray, before: np.ndarray | None) -> np.ndarray:
    """The located module's face to dock with: the one facing `face`, or, once one was
    chosen (`before`), the face whose normal is nearest its normal (the level frame's
    directions stay put: the choice does not flip between two faces seen at 45 degrees)."""
    if before is None:
        return locate.facing_face(fix, face)
    faces = [fix.pose @ geometry.face_pose(p) for p in mod.PORTS]
    best = max(faces, key=lambda f: float(f[:2, 0] @ before[:2, 0]))
    if best[:2, 0] @ before[:2, 0] < math.cos(math.radians(45.0)):
        return locate.facing_face(fix, face)
    return best


class Crawler(Controller):
    """The chain's crawl on top of the dock's moves and scans."""

    def __init__(self, arm: Arm, body: Body, crawl: Crawl, timeout_s: float):
        super().__init__(arm, body, timeout_s)
        self.crawl = crawl
        now = body.angles()
        self.held = {j: self.commanded.get(j, now[j[0]][0]) for j in arm.joints}
        self.bias = 0.0  # the yaw bias behind the arm (rad), as the last crawl left it
        self.back = reversed_gait(crawl.gait)

    def _targets(self, t: float, bias: float, amount: float, backwards: bool = False) -> dict:
        gait = self.back if backwards else self.crawl.gait
        wave = gait.targets(t, self.crawl.mapping)
        out = {}
        for m in self.crawl.mapping:
            out[(m, "pitch")] = amount * mod.APPROACH_AMPLITUDE_SCALE * wave[m]["pitch"]
            if m in self.crawl.steer:  # the gait's own yaw wave, the steering bias on it
                out[(m, "yaw")] = amount * mod.APPROACH_AMPLITUDE_SCALE * wave[m]["yaw"] + bias
        out.update(self.held)
        return out

    def go(
        self, cycles: float, heading: float, listen: bool = False, backwards: bool = False
    ) -> bool:
        """Crawl `cycles` gait cycles holding the line of travel to `heading` (rad, level
        frame: each cycle the yaws behind the arm are biased by APPROACH_STEER_GAIN x its
        error), then ramp back to rest (pitches level); True when `listen` and the face
        heard the module (the crawl stops there). `backwards`: the gait reversed, yaws
        held."""
        period = self.crawl.gait.period
        per_cycle = max(1, round(period / mod.SERVO_COMMAND_PERIOD))
        n = max(1, round(cycles * per_cycle))
        limit = math.radians(mod.APPROACH_MAX_BIAS_DEG)
        heard, peak, bias = False, 0.0, self.bias
        k = 0
        for k in range(n):  # noqa: B007 (k is where the crawl stopped)
            if k % per_cycle == 0 and not backwards:
                u = self.travel()
                err = (heading - math.atan2(u[1], u[0]) + math.pi) % (2 * math.pi) - math.pi
                bias = self.crawl.left * float(
                    np.clip(mod.APPROACH_STEER_GAIN * err, -limit, limit)
                )
            self.body.set_targets(self._targets(k * mod.SERVO_COMMAND_PERIOD, bias, 1.0, backwards))
            self.wait(1)
            if listen:
                now = self.body.heard()
                peak = max(peak, now)
                if now >= mod.APPROACH_HEAR or 0 < now < mod.APPROACH_FALLING * peak:
                    heard = True
                    break
        last = self._targets(k * mod.SERVO_COMMAND_PERIOD, bias, 1.0, backwards)
        rest = self._targets(0.0, bias, 0.0)
        steps = max(1, round(mod.MERGE_RAMP_S / mod.SERVO_COMMAND_PERIOD))
        for i in range(1, steps + 1):
            f = 0.5 - 0.5 * math.cos(math.pi * i / steps)
            self.body.set_targets({j: last[j] + f * (rest[j] - last[j]) for j in rest})
            self.wait(1)
        self.wait(max(1, round(mod.MERGE_REACH_HOLD_S / mod.SERVO_COMMAND_PERIOD)))
        self.bias = bias
        return heard

    def look(self) -> bool:
        """Turn the face through a fan (APPROACH_LOOK_DEG either side, APPROACH_LOOK_POINTS
        turns) and back: True when it heard anything."""
        home, heard = self.face(), False
        for t in np.radians(
            np.linspace(-mod.APPROACH_LOOK_DEG, mod.APPROACH_LOOK_DEG, mod.APPROACH_LOOK_POINTS)
        ):
            self.move(home @ geometry.transform(geometry.rot_z(t)))
            heard |= self.body.heard() > 0
        self.move(home)
        return heard

    def heading(self) -> float:
        """The line of travel's heading now (rad, level frame)."""
        u = self.travel()
        return math.atan2(u[1], u[0])

    def base(self) -> np.ndarray:
        """The arm's base module's frame (its own yaw taken as zero) in the level frame."""
        return geometry.transform(self.body.attitude()) @ _base_frame(self.arm,
                                                                      self.body.angles())

    def travel(self) -> np.ndarray:
        """The way the chain crawls (unit x, y in the level frame)."""
        v = self.base()[:2, :3] @ np.asarray(self.crawl.along[1])
        return v / np.linalg.norm(v)

    def locate(self) -> locate.Fix | None:
        """Scan at the face, then fit the module within sensing range ahead (None: nothing
        heard in the scan)."""
        self.faces, self.readings = [], []
        home = self.face()
        self.scan(home, *mod.MERGE_FIRST_SCAN)
        self.move(home)
        if not any(r > 0 for r in self.readings):
            return None
        ahead = home @ geometry.transform(None, [mod.APPROACH_LOOK_AHEAD_M, 0.0, 0.0])
        return locate.fit(
            self.faces, self.readings, ahead[:2, 3], mod.APPROACH_SPAN_M, mod.APPROACH_GRID_M
        )


def approach(
    arm: Arm, body: Body, crawl: Crawl, timeout_s: float = mod.APPROACH_TIMEOUT_S
) -> ApproachResult:
    """Search, then close in on a free module until its face lies within the merge dock's
    reach (APPROACH_READY_M ahead of the drawn-back face, APPROACH_READY_SIDE_M to a side,
    APPROACH_READY_TURN_DEG turned). It expects the arm drawn back (merge_dock.draw_back)
    and leaves it in the dock's pose."""
    c = Crawler(arm, body, crawl, timeout_s)
    fixes: list[locate.Fix] = []

    def ended(ready: bool, reason: str, latched: bool = False) -> ApproachResult:
        return ApproachResult(ready, c.periods * mod.SERVO_COMMAND_PERIOD, fixes, latched, reason)

    try:
        line = c.heading()
        crawled, step = 0.0, mod.APPROACH_LOOK_EVERY_M / mod.APPROACH_STRIDE_M
        while not c.look():
            if crawled >= mod.APPROACH_SEARCH_M / mod.APPROACH_STRIDE_M:
                return ended(False, f"nothing heard in {crawled:.0f} gait cycles of crawling")
            if c.go(step, line, listen=True):
                break
            crawled += step
        lost = backs = 0
        target = None
        while True:
            fix = c.locate()
            if fix is None:
                lost += 1
                if lost > mod.APPROACH_LOST_SCANS:
                    return ended(False, "the module was heard, then lost")
                c.go(1.0, c.heading())
                continue
            fixes.append(fix)
            face = c.face()
            target = _same_face(fix, face, target)
            dock = target @ FACE_TO_FACE
            rel = np.linalg.inv(face) @ dock
            turn = math.degrees(math.atan2(rel[1, 0], rel[0, 0]))
            near = rel[0, 3] < mod.APPROACH_READY_M
            if (
                near
                and abs(rel[1, 3]) < mod.APPROACH_READY_SIDE_M
                and abs(turn) < mod.APPROACH_READY_TURN_DEG
            ):
                return ended(True, "within reach")
            if near:  # too close to line up: back off and come in again
                backs += 1
                if backs > mod.APPROACH_BACK_OFFS:
                    return ended(
                        False,
                        f"the module's face stays {rel[1, 3] * 1000:.0f} mm to "
                        f"the side and turned {turn:.0f} deg, out of reach",
                    )
                c.go(mod.APPROACH_BACK_CYCLES, c.heading(), backwards=True)
                continue
            if abs(rel[1, 3]) < mod.APPROACH_READY_SIDE_M:  # in line: crawl straight on
                c.go(float(np.clip((rel[0, 3] - mod.APPROACH_STOP_M) / mod.APPROACH_STRIDE_M,
                                   1.0, mod.APPROACH_MAX_CYCLES)), c.heading())
                continue
            # where the arm's base must come for the face to stand APPROACH_STOP_M off the
            # dock (the arm held: the face is fixed to the base), and a point behind that
            # along its line of travel, nearer as it nears: the base steered through them
            # comes in square (steering the face itself overshoots: the turn swings it)
            base = c.base()
            want = dock @ geometry.transform(None, [-mod.APPROACH_STOP_M, 0.0, 0.0]) @ (
                np.linalg.inv(face) @ base)
            line = want[:2, :3] @ np.asarray(crawl.along[1])
            line /= np.linalg.norm(line)
            gap = float(np.linalg.norm(want[:2, 3] - base[:2, 3]))
            lead = mod.APPROACH_LEAD * max(0.0, gap - mod.APPROACH_LEAD_FROM_M)
            to = want[:2, 3] - lead * line - base[:2, 3]
            ahead = float(to @ c.travel())
            c.go(float(np.clip(ahead / mod.APPROACH_STRIDE_M, 1.0, mod.APPROACH_MAX_CYCLES)),
                 math.atan2(to[1], to[0]))
    except Latched:
        return ended(True, "latched", latched=True)
    except TimeoutError:
        return ended(False, f"not within reach in {timeout_s:.0f} s")
