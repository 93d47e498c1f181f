"""conro_mj: a physics-simulated testbed for Conro modular robots.

The pipeline, top to bottom: `load_assembly` -> `build_model` -> `Sim` -> IR links ->
`discover` -> `identify` -> `walk` (gait through the identified mapping, or a controller
on the modules' reports); `steer` walks it closed loop to a heading or a goal.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede dm_control

from conro_mj.control.catalog import load_catalog  # noqa: E402
from conro_mj.physics.sim import PhysicsDiverged, Sim  # noqa: E402
from conro_mj.robot.assembly import Assembly, AssemblyError, load_assembly  # noqa: E402
from conro_mj.robot.model import Robot, build_model  # noqa: E402
from conro_mj.runs.pipeline import discover, identify, sense, walk  # noqa: E402
from conro_mj.runs.steer import steer  # noqa: E402
from conro_mj.sense.discovery import DiscoveryResult  # noqa: E402
from conro_mj.sense.observe import Observation  # noqa: E402
from conro_mj.topology.identification import Identification  # noqa: E402

__all__ = [
    "Assembly", "AssemblyError", "DiscoveryResult", "Identification", "Observation",
    "PhysicsDiverged", "Robot", "Sim", "build_model", "discover", "identify", "load_assembly",
    "load_catalog", "sense", "steer", "walk",
]
