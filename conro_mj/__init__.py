"""conro_mj: a physics-simulated testbed for Conro modular robots."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede dm_control

from conro_mj.assembly import Assembly, AssemblyError, load_assembly

__all__ = ["Assembly", "AssemblyError", "load_assembly"]
