"""Shared fixtures: small robots built once per session."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from hypothesis import settings  # noqa: E402

# Property tests draw the same examples on every run (CI included): a failure reproduces.
settings.register_profile("conro", derandomize=True)
settings.load_profile("conro")
