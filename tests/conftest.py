"""Shared fixtures: small robots built once per session."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
