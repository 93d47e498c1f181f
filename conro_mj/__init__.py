"""conro_mj: a physics-simulated testbed for Conro modular robots."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede dm_control

from conro_mj.assembly import Assembly, AssemblyError, load_assembly  # noqa: E402
from conro_mj.model import Robot, build_model  # noqa: E402
from conro_mj.sim import PhysicsDiverged, Sim  # noqa: E402

__all__ = ["Assembly", "AssemblyError", "PhysicsDiverged", "Robot", "Sim", "build_model",
           "load_assembly"]
