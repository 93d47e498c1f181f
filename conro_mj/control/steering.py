"""Steering: any gait held to a heading or walked to a goal, from the modules' own sensors.

The heading estimate is the robot's turn since the start: every module's yaw from its
inertial sensor's attitude, relative to its start, averaged over the modules and over one
gait cycle so the gait's own sway cancels (HeadingEstimate). A turn command u in [-1, 1]
mixes two modulations: u * bias added to every yaw joint's offset (a module whose
accelerometer says it lies belly-up turns the other way; the modules of a rolling ring all
one way), and one side's swing scaled up and the other's down (the sides from the discovered
structure). How much a command turns the robot, how fast it walks and at what angle to its
estimate it travels are a gait's `Calibration`, measured on the bench. A robot with limbs on
both sides can also turn in place: a spin reverses one side's yaw swing (its feet sweep
forwards while the other side's sweep back, as a tank turns) and stills the centre line's
(a girdle swinging there pushes the robot on: it pivots about a foot). The calibration
measures both spins; the controller turns in place first where a heading or goal lies far
off and a spin turns that way in place.

Angles and positions are in the start frame: x along the gait's declared heading when the
gait starts, y to its left; degrees counter-clockwise.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from itertools import pairwise

import numpy as np

from conro_mj.control.controller import GaitController
from conro_mj.control.gait import Gait
from conro_mj.robot import module as mod
from conro_mj.sense.observe import Observation

__all__ = [
    "COMMANDS", "GOAL_RADIUS_M", "IN_PLACE_RADIUS_M", "IN_PLACE_RATE_DPS", "PRIOR_RATE_DPS",
    "REFINE_MIN", "SIDE_MIN_M", "SPINS", "TURN_BIAS_DEG", "Calibration", "HeadingEstimate",
    "Steering", "calibrate", "has_sides", "side_prior", "wrap_deg",
]

# Control choices, not physical numbers (chosen on the quadruped and snake8 at friction 0.3):
TURN_BIAS_DEG = {False: 20.0, True: 3.0}  # the yaw bias of a full turn command: walker, ring
# s for a turn command to swing from straight to full: a rolling ring leans into its turn
# and falls over when the lean is reversed at once; a walker thrown into a full turn at once
# tilted past 60 degrees now and then (2 of 48 development goals, none slewed over 0.5 s)
COMMAND_SLEW_S = {False: 0.5, True: 2.0}
SIDE_GAIN = 0.5  # a full turn command scales one side's swing by 1 + this, the other's 1 - it
SIDE_MIN_M = 0.02  # modules closer than this to the centre line belong to neither side
HEADING_TAU_S = 2.0  # s to correct a heading error (proportional part)
INTEGRAL_TAU_S = 8.0  # s, the slower integral part (removes a steady drift)
GOAL_RADIUS_M = 0.03  # the dead-reckoned goal counts as reached this close
PASS_RADIUS_M = 0.10  # or passed this close, the goal now behind
# A walker heads for a goal within 90 degrees of its travel on the arc through it (pure
# pursuit) where that arc needs at most this share of its fastest turn that way, room for
# the command's and the estimate's lag; a ring (its turn lags a 2 s slew) and sharper arcs
# turn by the heading law. Chosen on development goals (docs/steering.md).
PURSUIT_SHARE = 0.5
# ... and a goal further than this is steered for as if it were this far (a look-ahead): on
# the arc through a goal 8 m off the correction was too weak to hold its line against the
# gait's own drift (1 m to one side and back). As far as the measured goals (2 m): 1 m cost
# development trees 1 of 34 (docs/steering.md)
PURSUIT_AHEAD_M = 2.0
CALIBRATION_S = 8.0  # s of each calibration run (the first gait cycle and ramp not measured)
# Turning in place: a spin counts as one when it turns at least IN_PLACE_RATE_DPS with its
# centre of mass on a circle of at most IN_PLACE_RADIUS_M (path speed / heading rate: a
# turn about a point within one module's length of the centre of mass)
IN_PLACE_RATE_DPS = 5.0
IN_PLACE_RADIUS_M = mod.LENGTH
SPIN_ABOVE_DEG = 60.0  # control choice: a heading this far off is turned to in place ...
SPIN_UNTIL_DEG = 10.0  # ... until it is this near (then the walking controller takes over)
SPINS = (-1.0, 1.0)  # reverse the right side's swing, the left side's


def has_sides(sides: dict[int, float] | None) -> bool:
    """Whether any module lies off the centre line (`sides`: module -> offset to the left,
    m): else the side swing has nothing to turn the robot with."""
    return bool(sides) and any(abs(y) >= SIDE_MIN_M for y in sides.values())


def wrap_deg(a: float) -> float:
    """An angle in degrees brought into [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


COMMANDS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # the turn commands a calibration measures
# Where the gentlest of them tips the robot over, a calibration halves it until one stays
# upright, down to REFINE_MIN: a short chain crawling a tall wave rolls over under a
# 10 deg yaw bias, yet turns both ways, upright, under 5 deg (the synthesized snake6).
REFINE_MIN = 0.125
_GRID = np.linspace(-1.0, 1.0, 41)  # the commands the controller chooses among
STRAIGHT_CLOSE = 0.1  # a measured command this near the straight one stands in for it


@dataclass(frozen=True)
class Calibration:
    """How a gait responds to the turn command, measured on a test floor (`calibrate`):
    at each of `commands`, the heading rate (deg/s, from the robot's own estimate), the
    speed along the path (m/s) and the travel direction less the heading estimate (deg).
    Between commands the figures are interpolated; the response need not be linear, nor
    even monotonic or the same both ways (a chain may turn one way far more than the other).
    `mix` weighs the yaw bias and the side swing in a command; `limits` are the commands
    ever sent: the widest range about 0 none of whose bench runs tipped the robot over.
    The `spin_*` figures are the same three of each of SPINS (zeros: not measured, a gait
    without sides), `spin_tipped` whether its run tipped. `roll_scale` is a rolling ring's
    effective radius over the round ring's (n x LENGTH / 2 pi): the path it rolled going
    straight over the path its wheel odometry counted (1: not a ring)."""

    commands: tuple[float, ...]
    rates_dps: tuple[float, ...]
    speeds_mps: tuple[float, ...]
    travel_deg: tuple[float, ...]
    mix: tuple[float, float] = (1.0, 0.0)
    limits: tuple[float, float] = (-1.0, 1.0)
    spin_rates_dps: tuple[float, float] = (0.0, 0.0)
    spin_speeds_mps: tuple[float, float] = (0.0, 0.0)
    spin_travel_deg: tuple[float, float] = (0.0, 0.0)
    spin_tipped: tuple[bool, bool] = (False, False)
    roll_scale: float = 1.0

    def rate(self, u):
        return np.interp(u, self.commands, self.rates_dps)

    def speed(self, u: float) -> float:
        return float(np.interp(u, self.commands, self.speeds_mps))

    def travel(self, u: float) -> float:
        return float(np.interp(u, self.commands, self.travel_deg))

    def _grid(self) -> np.ndarray:
        lo, hi = self.limits
        return _GRID[(_GRID >= lo - 1e-9) & (_GRID <= hi + 1e-9)]

    def command_for(self, rate_dps: float) -> float:
        """The command within `limits` whose heading rate is nearest `rate_dps` (the
        smallest such)."""
        grid = self._grid()
        miss = np.abs(self.rate(grid) - rate_dps) + 1e-3 * np.abs(grid)
        return float(grid[int(np.argmin(miss))])

    @cached_property
    def turn_range_dps(self) -> tuple[float, float]:
        """The slowest and fastest heading rates a command within `limits` gives (deg/s,
        counter-clockwise positive; computed once: the controller asks every period)."""
        rates = self.rate(self._grid())
        return float(rates.min()), float(rates.max())

    def spin_radius_m(self, spin: float) -> float:
        """The radius of the circle the centre of mass runs on during a spin (m; inf when it
        does not turn)."""
        rate = math.radians(abs(self.spin_figure(spin, self.spin_rates_dps)))
        return self.spin_figure(spin, self.spin_speeds_mps) / rate if rate > 0 else math.inf

    def in_place(self) -> dict[float, float]:
        """The spins that turn the robot in place (at least IN_PLACE_RATE_DPS on a circle of
        at most IN_PLACE_RADIUS_M, upright): spin -> its rate (deg/s)."""
        return {s: r for s, r, tipped in zip(SPINS, self.spin_rates_dps, self.spin_tipped,
                                             strict=True)
                if abs(r) >= IN_PLACE_RATE_DPS and self.spin_radius_m(s) <= IN_PLACE_RADIUS_M
                and not tipped}

    def spin_towards(self, turn_deg: float) -> float | None:
        """The spin that turns in place the way of `turn_deg` (+ counter-clockwise), the
        faster if both do; None if none does."""
        ways = [(abs(r), s) for s, r in self.in_place().items() if r * turn_deg > 0]
        return max(ways)[1] if ways else None

    def spin_figure(self, spin: float, figures: tuple[float, float]) -> float:
        """One of the `spin_*` figures of `spin` (one of SPINS)."""
        return figures[SPINS.index(spin)]

    def to_json(self) -> dict:
        return {"commands": list(self.commands),
                "rates_dps": [round(x, 3) for x in self.rates_dps],
                "speeds_mps": [round(x, 4) for x in self.speeds_mps],
                "travel_deg": [round(x, 2) for x in self.travel_deg],
                "mix": [round(x, 4) for x in self.mix], "limits": list(self.limits),
                "spin_rates_dps": [round(x, 3) for x in self.spin_rates_dps],
                "spin_speeds_mps": [round(x, 4) for x in self.spin_speeds_mps],
                "spin_travel_deg": [round(x, 2) for x in self.spin_travel_deg],
                "spin_tipped": list(self.spin_tipped), "roll_scale": round(self.roll_scale, 4)}


# Holding a heading with no bench run: the side-swing command's assumed effect on a walker
# with sides. A wider swing on the left (u > 0) pushes that side on harder, so the robot
# turns clockwise. Measured on 16 eight-module trees of the development sample (2026-12-24;
# the side swing alone at u = -1 and +1, 8 s each): 14 turned that way, by 2-25 deg/s per
# unit command (median 8.7). The rate only sets the controller's gain; chosen on the
# development sample's 400 trees (docs/synthesis.md).
PRIOR_RATE_DPS = 20.0


def side_prior(rate_dps: float = PRIOR_RATE_DPS) -> Calibration:
    """The assumed Calibration of a walker with sides, for a heading held without a bench
    calibration (no simulator truth anywhere): the side swing alone turning it clockwise at
    `rate_dps` per unit command. Its speed and travel angle are unknown (0): it holds a
    heading, but dead-reckons no goal and makes no turn in place; a robot without sides (no
    module off its centre line) is left as its gait runs it."""
    if not (math.isfinite(rate_dps) and rate_dps > 0):
        raise ValueError(f"a prior's turn rate is a positive number of deg/s, got {rate_dps!r}")
    zeros = (0.0,) * len(COMMANDS)
    return Calibration(COMMANDS, tuple(-rate_dps * u for u in COMMANDS), zeros, zeros,
                       mix=(0.0, 1.0))


class HeadingEstimate:
    """The robot's turn since the start (degrees, counter-clockwise), from the reports: each
    module's yaw from its sensor's attitude (the horizontal direction of its x axis, or of
    its y axis for a rolling ring, whose x turns through the vertical), relative to its
    start, averaged over the modules (weighted by how level that axis lies) and over the
    last gait cycle, brought forward to the present (`now`)."""

    def __init__(self, obs: Observation, period_s: float, rolls: bool):
        dt = obs.period
        self.axis = 1 if rolls else 0
        self.start = self._yaws(obs)[0]
        self.last = np.zeros_like(self.start)
        self.window: deque = deque(maxlen=max(1, round(period_s / dt)))
        self.window.append(0.0)
        self.averages: deque = deque([0.0], maxlen=self.window.maxlen + 1)  # a cycle of them
        self.period_s, self.dt, self.now = period_s, dt, 0.0

    def _yaws(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        v = obs.attitude[:, :, self.axis]  # the axis in the level frame
        return np.arctan2(v[:, 1], v[:, 0]), np.hypot(v[:, 0], v[:, 1]) ** 2

    def update(self, obs: Observation) -> float:
        """Fold one report in; returns the turn now (degrees)."""
        yaw, weight = self._yaws(obs)
        # unwrapped per module: each step is the shortest way from the last
        self.last = self.last + (yaw - self.start - self.last + np.pi) % (2 * np.pi) - np.pi
        turn = float(np.sum(weight * self.last) / max(float(weight.sum()), 1e-9))
        self.window.append(math.degrees(turn))
        average = float(np.mean(self.window))
        self.averages.append(average)
        # the cycle's average is half a cycle old, and the reports older by their delay:
        # brought forward at the rate from one cycle's average to the next
        cycles = (len(self.averages) - 1) * self.dt
        rate = (average - self.averages[0]) / cycles if cycles > 0 else 0.0
        self.now = average + rate * (self.period_s / 2 + obs.t - obs.sampled)
        return self.now


class Steering:
    """A gait steered to `heading_deg` (start frame) or to `goal` (x, y in m, start frame;
    it steers towards it by dead reckoning and is `done` there).

    Two modulations turn it, mixed by the calibration: a yaw bias on every module, and a
    swing larger on one side than the other (`sides`: module -> its offset to the left of
    the centre line, m, from the structure; None: no side modulation). `turn` and `mix` fix
    the command instead (calibration runs), `spin` (one of SPINS) a turn in place. `base` is
    the controller steered (anything with GaitController's `parts`, such as a RingRoller);
    None: the gait, open loop. `turn_in_place=False` never turns in place (a spin sweeps the
    robot's whole footprint: not next to something it must not push). `spinning` is the spin
    now under way (None: walking), `spins` the turns in place made: [start s, end s or None
    while under way, spin]."""

    def __init__(self, gait: Gait, mapping: dict[int, str], calibration: Calibration | None,
                 heading_deg: float = 0.0, goal: tuple[float, float] | None = None,
                 turn: float | None = None,
                 sides: dict[int, float] | None = None, mix: tuple[float, float] | None = None,
                 base=None, spin: float | None = None, turn_in_place: bool = True):
        if calibration is None and turn is None:
            raise ValueError("steering needs a calibration (or a fixed turn command)")
        if spin is not None and spin not in SPINS:
            raise ValueError(f"a spin is one of {SPINS}, got {spin!r}")
        self.gait, self.mapping, self.cal = gait, mapping, calibration
        self.sides = sides
        self.mix = mix if mix is not None else (calibration.mix if calibration else (1.0, 0.0))
        self.heading_deg, self.goal, self.fixed = heading_deg, goal, turn
        self.spinning, self.turn_in_place = spin, turn_in_place
        self.spins: list[list] = []
        self.bias = math.radians(TURN_BIAS_DEG[gait.rolls])
        self._open = GaitController(gait, mapping) if base is None else base
        self.position = np.zeros(2)
        self.estimate = self.u = self._integral = self._t = 0.0
        self.trace: list[tuple[float, float, float, float]] = []  # t, heading, x, y
        self._recent: deque = deque()
        self._done = False

    def start(self, obs: Observation) -> None:
        self._open.start(obs)
        self.dt = obs.period
        self._heading = HeadingEstimate(obs, self.gait.period, self.gait.rolls)
        self._recent = deque(maxlen=max(1, round(self.gait.period / self.dt)))  # commands
        if self.gait.rolls:
            sense = np.ones(len(obs.modules))
        else:
            sense = np.where(obs.accel[:, 2] >= 0, 1.0, -1.0)  # belly-up turns the other way
        self._sense = sense
        side = np.zeros(len(obs.modules))
        if self.sides is not None and not self.gait.rolls:
            y = np.array([self.sides.get(m, 0.0) for m in obs.modules])
            side = np.where(np.abs(y) >= SIDE_MIN_M, np.sign(y), 0.0)
        self._side = side[:, None]
        self._radius = len(obs.modules) * mod.LENGTH / (2 * math.pi)  # a rolling ring's

    @property
    def done(self) -> bool:
        return self._done

    def travel_deg(self) -> float:
        """The estimated direction of travel (start frame). The calibrated travel angle is a
        steady gait's: it comes in over the ramp and the first cycle (the cycle's average
        of the heading takes in the gait's offsets only as they ramp)."""
        if self.cal is None:
            return self.estimate
        if self.spinning is not None:
            return self.estimate + self.cal.spin_figure(self.spinning, self.cal.spin_travel_deg)
        g = self.gait
        grown = min(1.0, self._t / (g.ramp_s + g.period)) if g.ramp_s + g.period > 0 else 1.0
        return self.estimate + grown * self.cal.travel(self._u_mean())

    def _u_mean(self) -> float:
        return float(np.mean(self._recent)) if self._recent else 0.0

    def act(self, obs: Observation) -> np.ndarray:
        self._t, self._obs = obs.t, obs
        self.estimate = self._heading.update(obs)
        ramp = min(1.0, obs.t / self.gait.ramp_s) if self.gait.ramp_s > 0 else 1.0
        theta = self.travel_deg()  # the direction it went in the period just ended
        if self.fixed is None or self.gait.rolls:  # a ring's odometry needs no calibration
            self._dead_reckon(ramp, theta)
        if self.fixed is not None:
            self.u = self.fixed
        else:
            u, slew = self._command(ramp, theta), COMMAND_SLEW_S[self.gait.rolls]
            if slew > 0:
                step = self.dt / slew
                u = min(self.u + step, max(self.u - step, u))
            self.u = u
        self._recent.append(self.u)
        base_ramp, offset, swing = self._open.parts(obs)  # the base's own ramp (a ring's: 1)
        if self.spinning is not None:  # one side's feet sweep forwards: a turn in place
            swing = swing.copy()
            side = self._side[:, 0]
            swing[:, 0] *= np.where(side * self.spinning > 0, -1.0, np.where(side, 1.0, 0.0))
            self.trace.append((obs.t, self.travel_deg(), *self.position))
            return base_ramp * (offset + swing)
        yaw_u, side_u = self.mix[0] * self.u, self.mix[1] * self.u
        scale = np.maximum(0.0, 1.0 + SIDE_GAIN * side_u * self._side)
        targets = base_ramp * (offset + swing * scale)
        targets[:, 0] += ramp * yaw_u * self.bias * self._sense
        self.trace.append((obs.t, self.travel_deg(), *self.position))
        return targets

    def _dead_reckon(self, ramp: float, theta_deg: float) -> None:
        """Advance the position estimate by one control period along `theta_deg`, the
        travel direction."""
        cal = self.cal
        if self.gait.rolls:  # a wheel's odometry: how fast the ring turns over, times its
            # radius (its effective one as the bench measured it); rolling along y x up
            # turns it about +y (no slip at the floor)
            scale = 1.0 if cal is None else cal.roll_scale
            speed = float(np.mean(self._obs.gyro[:, 1])) * self._radius * scale
        elif self.spinning is not None:  # the spin's own drift, as the bench measured it
            speed = cal.spin_figure(self.spinning, cal.spin_speeds_mps)
        else:
            speed = cal.speed(self._u_mean())
        theta = math.radians(theta_deg)
        self.position += ramp * speed * self.dt * np.array([math.cos(theta), math.sin(theta)])

    def _command(self, ramp: float, theta: float) -> float:
        """The turn command for this period; `theta` is the travel direction (deg)."""
        cal, dt = self.cal, self.dt
        want = self.heading_deg
        turn = None  # the way to turn to the goal (degrees, + counter-clockwise)
        if self.goal is not None:
            to = np.asarray(self.goal) - self.position
            want = math.degrees(math.atan2(to[1], to[0]))
            near = float(np.hypot(*to))
            # there, or at the closest pass (the goal now behind): circling would not help
            if near < GOAL_RADIUS_M or (near < PASS_RADIUS_M
                                        and abs(wrap_deg(want - theta)) > 90.0):
                self._done = True
            turn = self._way_round(to, want, theta)
        if self._done:  # there: no new turn (the run ends with this period)
            return self.u
        if self.spinning is not None:  # where it walks once the spin ends
            theta = self.estimate + cal.travel(0.0)
        err = wrap_deg(want - theta)
        if self._spin_to(err, wrap_deg(want - self.estimate - cal.travel(0.0))):
            return 0.0
        shorter = turn is not None and abs(turn - err) < 1e-6  # the way round is the shorter
        if shorter and abs(err) <= 90.0 and not self.gait.rolls:
            rate = self._pursuit(err, near)
            if rate is not None:
                return cal.command_for(rate)
        want_rate = (err if turn is None else turn) / HEADING_TAU_S + self._integral
        lo, hi = cal.turn_range_dps
        if lo < want_rate < hi:  # no wind-up while the command saturates
            self._integral += err / (HEADING_TAU_S * INTEGRAL_TAU_S) * dt
        return cal.command_for(want_rate)

    def _pursuit(self, err: float, near: float) -> float | None:
        """The heading rate (deg/s) of the arc that leaves along the travel direction and
        runs through the goal (pure pursuit: 2 v sin(err) / distance, the distance at most
        PURSUIT_AHEAD_M), where it needs at most PURSUIT_SHARE of the fastest turn that way;
        None otherwise (the heading law then)."""
        lo, hi = self.cal.turn_range_dps
        fastest = hi if err > 0 else lo
        if fastest * err <= 0:  # it cannot turn that way at all
            return None
        v = self.cal.speed(self._u_mean())
        ahead = min(max(near, 1e-3), PURSUIT_AHEAD_M)
        rate = math.degrees(2.0 * v * math.sin(math.radians(err)) / ahead)
        return rate if abs(rate) <= PURSUIT_SHARE * abs(fastest) else None

    def _spin_to(self, err: float, walk_err: float | None = None) -> bool:
        """Whether to turn in place now (setting `spinning`): from SPIN_ABOVE_DEG off (`err`,
        the shorter way: a turn in place has no circle to keep clear of the goal), with a
        spin that turns that way in place, until SPIN_UNTIL_DEG off; never for a ring or a
        controller with a fixed command or told not to. `walk_err` is the error of the way
        it walks once a spin ends (at command 0; None: `err`): a spin starts only where both
        lie that far off the same way, and ends on it (a gait whose travel angle changes
        with the command started and ended a spin every other period on one error each)."""
        if self.fixed is not None or self.gait.rolls or not self.turn_in_place:
            return False
        walk_err = err if walk_err is None else walk_err
        if self.spinning is not None:
            rate = self.cal.spin_figure(self.spinning, self.cal.spin_rates_dps)
            if abs(walk_err) > SPIN_UNTIL_DEG and rate * walk_err > 0:
                return True
            self.spinning = None  # there (or past it): walk on
            self.spins[-1][1] = self._t
            return False
        if min(abs(err), abs(walk_err)) > SPIN_ABOVE_DEG and err * walk_err > 0:
            self.spinning = self.cal.spin_towards(walk_err)
            if self.spinning is not None:
                self.spins.append([self._t, None, self.spinning])
        return self.spinning is not None

    def _way_round(self, to: np.ndarray, want: float, theta: float) -> float:
        """The turn (degrees, + counter-clockwise) to make towards a goal: the quicker of
        left and right at the calibrated fastest rates each way, leaving out a way the robot
        cannot turn and one whose tightest circle holds the goal (turning would orbit it);
        0 (straight on) when neither will do."""
        lo, hi = self.cal.turn_range_dps
        left = (want - theta) % 360.0
        ways = []
        for angle, rate in ((left, hi), (left - 360.0, lo)):
            if rate * angle > 0 and not self._inside(to, rate, theta):
                ways.append((angle / rate, angle))
        return min(ways)[1] if ways else 0.0

    def _inside(self, to: np.ndarray, rate: float, theta: float) -> bool:
        """Whether the goal lies inside the circle the robot turns on at `rate` (deg/s;
        radius: the calibrated speed there over the rate)."""
        radius = self.cal.speed(self.cal.command_for(rate)) / math.radians(abs(rate))
        a = math.radians(theta + (90.0 if rate > 0 else -90.0))
        centre = radius * np.array([math.cos(a), math.sin(a)])  # from the robot
        return float(np.hypot(*(to - centre))) < radius


def calibrate(run: Callable[[Steering], tuple[np.ndarray, np.ndarray, list, bool]], gait: Gait,
              mapping: dict[int, str], sides: dict[int, float] | None = None,
              base: Callable[[], object] | None = None, spins: bool = True) -> Calibration:
    """Measure a gait's Calibration on a test floor, as one measures a robot with a tape:
    `run(steering)` drives a fresh copy of the robot with the steering controller for
    CALIBRATION_S and returns (times, start-frame centre-of-mass path (k, 2), the
    controller's trace, whether it tipped over). Commands +-1 on each modulation alone, then
    COMMANDS on their mix (each weighted by how much it turned, signed so they add; where
    the gentlest command of a side tipped the robot, halved until one did not, down to
    REFINE_MIN); the turn rates come from the robot's own heading estimate, the speed and
    travel angle from the path; then (unless `spins` is False) each of SPINS where the robot
    has modules off its centre line. `base` makes the controller steered in each run (None:
    the gait, open loop)."""
    skip = gait.ramp_s + gait.period
    odometry, rolled = {}, {}  # a ring's path as its odometry counted it and as it rolled

    def one(u: float, mix: tuple[float, float], spin: float | None = None):
        s = Steering(gait, mapping, None, turn=u, sides=sides, mix=mix,
                     base=None if base is None else base(), spin=spin)
        times, path, trace, tipped = run(s)
        tr = np.array(trace)
        keep = tr[:, 0] >= skip
        rate = float(np.polyfit(tr[keep, 0], tr[keep, 1], 1)[0]) if keep.sum() > 2 else 0.0
        # the path sampled once per gait cycle: its sway averages out, its arcs do not
        t = np.arange(skip, times[-1] + 1e-9, gait.period)
        p = np.stack([np.interp(t, times, path[:, 0]), np.interp(t, times, path[:, 1])], 1)
        seg = np.diff(p, axis=0)
        run_s = t[-1] - t[0] if len(t) > 1 else 0.0
        path = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
        speed = path / run_s if run_s > 0 else 0.0
        if gait.rolls:  # the path its wheel odometry counted (the trace's x, y)
            counted = np.diff(np.stack([np.interp(t, tr[:, 0], tr[:, k]) for k in (2, 3)], 1),
                              axis=0)
            odometry[u, mix] = float(np.hypot(counted[:, 0], counted[:, 1]).sum())
            rolled[u, mix] = path
        # a chord of an arc runs along the heading halfway along it
        heading_at = np.interp((t[1:] + t[:-1]) / 2, tr[:, 0], tr[:, 1])
        travel = np.radians(np.degrees(np.arctan2(seg[:, 1], seg[:, 0])) - heading_at)
        weight = np.hypot(seg[:, 0], seg[:, 1])
        offset = math.degrees(math.atan2(float(np.sum(weight * np.sin(travel))),
                                         float(np.sum(weight * np.cos(travel)))))
        return rate, speed, offset, tipped

    def gain(mix):
        return (one(1.0, mix)[0] - one(-1.0, mix)[0]) / 2

    g_yaw = gain((1.0, 0.0))
    g_side = 0.0 if not sides or gait.rolls else gain((0.0, 1.0))
    top = max(abs(g_yaw), abs(g_side), 1e-9)
    mix = (math.copysign(abs(g_yaw) / top, g_yaw), math.copysign(abs(g_side) / top, g_side))
    measured = {u: one(u, mix) for u in COMMANDS}
    for sign in (-1.0, 1.0):  # a side whose gentlest command tipped: try gentler ones
        u = sign * min(abs(c) for c in COMMANDS if c)
        while measured[u][3] and abs(u) / 2 >= REFINE_MIN - 1e-12:
            u /= 2
            measured[u] = one(u, mix)
    for u in _straight_commands(measured):  # where it walks straight, measured, not guessed
        measured[u] = one(u, mix)
    commands = tuple(sorted(measured))
    rates, speeds, travel, tipped = zip(*(measured[u] for u in commands), strict=True)
    sided = has_sides(sides)
    spun = ([one(0.0, mix, spin) for spin in SPINS] if spins and sided and not gait.rolls
            else [(0.0, 0.0, 0.0, False)] * len(SPINS))
    s_rates, s_speeds, s_travel, s_tipped = zip(*spun, strict=True)
    straight = (0.0, mix)
    scale = (rolled[straight] / odometry[straight]
             if gait.rolls and odometry[straight] > 0 and not measured[0.0][3] else 1.0)
    return Calibration(commands, rates, speeds, _unwrapped(travel), mix,
                       _untipped(commands, tipped), s_rates, s_speeds, s_travel,
                       tuple(bool(t) for t in s_tipped), scale)


def _straight_commands(measured: dict) -> list[float]:
    """Commands, interpolated, at which the heading rate crosses zero between two measured
    neighbours that stayed upright (command -> (rate, ..., tipped)), unless one of them is
    within STRAIGHT_CLOSE of it: the calibration measures there too, since a gait whose
    zero command turns walks straight at another whose travel angle and speed a straight
    line between its neighbours can miss by many degrees (the hexapod's: 17 between -1
    and -0.5)."""
    us = sorted(measured)
    out = []
    for a, b in pairwise(us):
        (ra, *_, ta), (rb, *_, tb) = measured[a], measured[b]
        if ta or tb or ra * rb > 0 or ra == rb:
            continue
        u = a + (b - a) * ra / (ra - rb)
        if min(abs(u - a), abs(u - b)) > STRAIGHT_CLOSE:
            out.append(round(u, 4))
    return out


def _untipped(commands, tipped) -> tuple[float, float]:
    """The widest range of commands about 0 whose bench runs all stayed upright."""
    zero = commands.index(0.0)
    if tipped[zero]:
        return (0.0, 0.0)
    lo = hi = zero
    while lo > 0 and not tipped[lo - 1]:
        lo -= 1
    while hi < len(commands) - 1 and not tipped[hi + 1]:
        hi += 1
    return (commands[lo], commands[hi])


def _unwrapped(degrees) -> tuple[float, ...]:
    """Travel angles made continuous from command to command (interpolation between them)."""
    out = [float(degrees[0])]
    for a in degrees[1:]:
        out.append(out[-1] + wrap_deg(float(a) - out[-1]))
    return tuple(out)
