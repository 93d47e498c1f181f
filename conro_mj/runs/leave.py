"""Leaving a dropped part behind: the heading away from it, and the gait to walk there with.

After an undock the host knows where the part was: on its last discovered structure, bent
by the joint angles the modules report. `away_heading` points from there through the robot
that is left; `away_gait` picks the new gait, or the same gait played backwards where that
goes nearer the way away (backing away, rather than turning round beside the part), on the
bench calibrations of the two (runs of a model of the discovered shape on a test floor, as
the steering layer calibrates any gait). Neither reads the scene's state; runs/reconfigure.py
drives the chosen gait closed loop (control/steering.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from conro_mj.control.gait import Gait, reversed_gait
from conro_mj.control.steering import Calibration, wrap_deg
from conro_mj.robot import geometry

__all__ = ["BACK_AWAY_BEYOND_DEG", "BACK_AWAY_SPEED", "away_gait", "away_heading"]

# Control choices, made on quadruped-drops-leg (its leg 9 at 8 s): a robot backs away with
# its gait played backwards when that goes nearer the way away, at least this fraction of
# the forward gait's speed, and upright and steerable both ways on the bench ...
BACK_AWAY_SPEED = 0.5
# ... tried where the way away is more than this from where the gait goes (behind the
# robot). 120 (only a part ahead) was also tried, on the undocks of
# scripts/bench_reconfigure.py's variants: 8 of 15 and 9 of 16 left behind, against 10 and
# 11 at 90 (for this angle those sets are a validation set, not held out)
BACK_AWAY_BEYOND_DEG = 90.0


def away_gait(gait: Gait, heading_deg: float, calibrate: Callable[[Gait], Calibration]
              ) -> tuple[Gait, Calibration, bool]:
    """The gait to walk `heading_deg` with (degrees from `gait`'s heading), its calibration
    (`calibrate(gait)`: a bench run of each) and whether it is the gait played backwards.
    That is tried where the heading is more than BACK_AWAY_BEYOND_DEG from where `gait`
    travels, and taken where it travels nearer the heading at BACK_AWAY_SPEED of the speed
    or more, and its bench runs stayed upright from some left to some right command (a
    gait played backwards was never tuned, and may tip or fail to steer)."""
    ahead = calibrate(gait)
    off = abs(wrap_deg(heading_deg - ahead.travel(0.0)))
    if off <= BACK_AWAY_BEYOND_DEG:
        return gait, ahead, False
    back = reversed_gait(gait)
    behind = calibrate(back)
    lo, hi = behind.limits
    if (abs(wrap_deg(heading_deg - behind.travel(0.0))) < off
            and behind.speed(0.0) >= BACK_AWAY_SPEED * ahead.speed(0.0) and lo < 0.0 < hi):
        return back, behind, True
    return gait, ahead, False


def away_heading(before, gait: Gait, mapping: dict[int, str], left: set[int], down,
                 angles: dict[int, tuple[float, float]] | None = None) -> float:
    """The heading (degrees counter-clockwise from `gait`'s) that points from the modules
    that `left` through the remaining robot's centre: away from what it dropped. Where they
    were comes from the robot `before` they left (its discovered structure) bent by the
    joint `angles` the modules report ((yaw, pitch) rad per module; the part's own as
    straight), seen in the heading module's x-y plane (`down`: the tilt reports, a belly-up
    heading module turns the other way). 0 when the structure does not say."""
    ref = next(m for m, role in mapping.items() if role == gait.heading_role)
    poses, _ = geometry.module_poses(before, angles or {})
    stay = [m for m in mapping if m in poses]
    gone = [m for m in left if m in poses]
    if ref not in poses or not stay or not gone:
        return 0.0
    away = (np.mean([poses[m][:3, 3] for m in stay], axis=0)
            - np.mean([poses[m][:3, 3] for m in gone], axis=0))
    x, y, _ = poses[ref][:3, :3].T @ away  # in the heading module's frame
    flip = -1.0 if down.get(ref, (0.0, 0.0, -1.0))[2] > 0 else 1.0
    bearing = math.atan2(y, x) - flip * math.radians(gait.heading_deg)
    return math.degrees(math.atan2(math.sin(bearing), math.cos(bearing))) * flip
