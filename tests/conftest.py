"""Shared fixtures: small robots built once per session."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from hypothesis import settings  # noqa: E402

# Property tests draw the same examples on every run (CI included): a failure reproduces.
settings.register_profile("conro", derandomize=True)
settings.load_profile("conro")

import sys  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _stop_ray_at_the_end():
    """Tests that run batches start one local Ray instance; stop it when the session ends."""
    yield
    if "ray" in sys.modules:
        from conro_mj.runs import engine

        engine.stop()
