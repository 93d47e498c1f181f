"""The closed-loop controller interface: sensor reports in, joint targets out.

Each control period `gait.run_controller` gives a controller the host's latest
`Observation` (sense/observe.py: joint angles and speeds, the inertial sensors) and commands
the joint targets it returns. A controller holds no handle on the simulation, so it can use
only what the modules report. Three kinds implement it: the open-loop gait (`GaitController`),
the steering layer (control/steering.py), and a user's own; any object with `start` and `act`
of these signatures will do.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from conro_mj.control.gait import Gait
from conro_mj.sense.observe import Observation

__all__ = ["Controller", "GaitController"]


@runtime_checkable
class Controller(Protocol):
    """What run_controller drives: `start` once with the first observation, then `act`
    every control period; targets are (n, 2) radians, rows as obs.modules, columns as
    module.JOINTS (clipped to the joint ranges by the servos)."""

    def start(self, obs: Observation) -> None: ...

    def act(self, obs: Observation) -> np.ndarray: ...

    @property
    def done(self) -> bool: ...


class GaitController:
    """An open-loop gait as a controller: targets from the clock alone, the observation
    ignored. `run_gait` is the same run computed in one go (the tests compare them)."""

    def __init__(self, gait: Gait, mapping: dict[int, str]):
        self.gait, self.mapping = gait, mapping
        self._amp = self._off = self._phase = None

    def start(self, obs: Observation) -> None:
        order = {m: self.mapping[m] for m in obs.modules}
        amp, off, phase = self.gait.wave_arrays(order)
        n = len(obs.modules)
        self._amp, self._off = amp.reshape(n, -1), off.reshape(n, -1)
        self._phase = 2 * np.pi * phase.reshape(n, -1)
        self._omega = 2 * np.pi / self.gait.period

    def act(self, obs: Observation) -> np.ndarray:
        ramp, offset, swing = self.parts(obs)
        return ramp * (offset + swing)

    def parts(self, obs: Observation) -> tuple[float, np.ndarray, np.ndarray]:
        """(ramp, offsets, the waves' swing about them) at the observation's time: targets
        are ramp * (offsets + swing), (n, 2) each (a steering layer reshapes the parts)."""
        g, t = self.gait, obs.t
        ramp = min(1.0, t / g.ramp_s) if g.ramp_s > 0 else 1.0
        return ramp, self._off, self._amp * np.sin(self._omega * t + self._phase)

    @property
    def done(self) -> bool:
        return False

