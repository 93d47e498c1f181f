"""A ring that rolls by feedback: each joint bent by where its module sits on the ring.

Every module reads from its attitude the angle alpha of its x axis in the ring's plane
(measured from the rolling direction towards the vertical) and bends its pitch joint by
AMPLITUDE * sin(2 alpha + PHASE) about the closed ring's 360/n. The bend depends on where on
the ring a module is, not on the time, so the ring holds one shape in the world while its
modules travel round it: an ellipse (the lowest deformation a closed ring allows) whose long
axis leans forward, so the ring keeps falling forward onto its leading side. Any number of
modules; no clock, no module order, and no message: each module's firmware computes its own
pitch target from its own sensor (Observation.own_attitude). The rolling direction is the
heading of a rolling gait (gait.heading_vector with rolls: y x vertical, y the pitch axes).
"""

from __future__ import annotations

import math

import numpy as np

from conro_mj.sense.observe import Observation

__all__ = ["AMPLITUDE_DEG", "PHASE_DEG", "RingRoller"]

# Control choices, chosen on rings of 6 and 8 modules at friction 0.3 (2 perturbed starts,
# 20 s; amplitude 25-40 deg x phase 25-55 deg, 2026-12-24): the setting all of whose eight
# neighbours also rolled on both. Reported on the other sizes (4-12) in docs/steering.md.
# (The former 40 deg, 45 deg, chosen on a coarser grid, rocked the held-out 12-ring in place.)
AMPLITUDE_DEG = 35.0
PHASE_DEG = 40.0
RAMP_S = 1.0  # s over which the bend grows from the closed ring's


class RingRoller:
    """The ring controller for a ring of `n` modules; `sense` -1 rolls it the other way.
    `parts(obs)` gives the ramp, the closed ring's bend and the feedback bend apart (the
    steering layer scales them like a gait's offsets and swing)."""

    done = False

    def __init__(self, n: int, amplitude_deg: float = AMPLITUDE_DEG,
                 phase_deg: float = PHASE_DEG, sense: float = 1.0):
        if n < 3:
            raise ValueError(f"a rolling ring needs at least 3 modules, got {n}")
        self.n, self.sense = n, float(sense)
        self.amplitude, self.phase = math.radians(amplitude_deg), math.radians(phase_deg)

    def start(self, obs: Observation) -> None:
        self._closed = np.zeros((len(obs.modules), 2))
        self._closed[:, 1] = -2 * math.pi / self.n

    def parts(self, obs: Observation) -> tuple[float, np.ndarray, np.ndarray]:
        r = obs.own_attitude  # each module bends its own joint from its own sensor
        x, y = r[:, :, 0], r[:, :, 1]
        forward = self.sense * np.cross(y, (0.0, 0.0, 1.0))
        forward /= np.maximum(np.linalg.norm(forward, axis=1, keepdims=True), 1e-9)
        alpha = np.arctan2(x[:, 2], np.einsum("ni,ni->n", x, forward))
        bend = np.zeros_like(self._closed)
        # the other sense measures alpha from the other side: its ellipse leans back
        bend[:, 1] = self.amplitude * np.sin(2 * alpha + self.sense * self.phase)
        ramp = min(1.0, obs.t / RAMP_S)
        return 1.0, self._closed, ramp * bend

    def act(self, obs: Observation) -> np.ndarray:
        ramp, closed, bend = self.parts(obs)
        return ramp * (closed + bend)

