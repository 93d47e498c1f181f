"""Output paths checked before a run starts, so a bad one fails at once with one line
(an InputError) instead of after minutes of simulation, and nothing is half-written."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from conro_mj.errors import InputError

__all__ = ["VIDEO_SUFFIXES", "check_output"]

VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")  # containers libx264 output can go in


def _existing_ancestor(path: Path) -> Path:
    """The nearest folder above `path` that exists (its parents are created on writing)."""
    here = path.parent
    while not here.exists() and here != here.parent:
        here = here.parent
    return here


def check_output(path: str | Path, what: str, suffixes: tuple[str, ...] = ()) -> Path:
    """`path` as a Path if a file can be written there; else InputError naming `what` (e.g.
    "--record") and why: a directory, a file in the way of its folder, no permission, or a
    suffix not in `suffixes` (when given). Creates nothing."""
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise InputError(f"{what} {path}: the file name must end in {', '.join(suffixes)}")
    if path.is_dir():
        raise InputError(f"{what} {path} is a directory; give a file path")
    if path.exists() and not os.access(path, os.W_OK):
        raise InputError(f"{what} {path}: the file is not writable")
    folder = _existing_ancestor(path)
    if not folder.is_dir():
        raise InputError(f"{what} {path}: {folder} is a file, not a folder")
    try:  # the one reliable test (root, read-only mounts, /proc): write and drop a probe
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise InputError(f"{what} {path}: cannot write in {folder} ({e.strerror or e})"
                         ) from None
    return path
