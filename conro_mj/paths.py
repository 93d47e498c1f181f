"""Output paths: checked before a run starts, so a bad one fails at once with one line (an
InputError) instead of after minutes of simulation; and written through a temporary file
beside the target that is renamed onto it only when complete, so a failed write (disk
full, no permission, a folder that vanished) is one line and leaves nothing half-written.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

from conro_mj.errors import InputError

__all__ = ["VIDEO_SUFFIXES", "Staged", "WriteError", "check_output", "write_failed",
           "write_files"]

VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")  # containers libx264 output can go in


class WriteError(InputError):
    """An output that could not be written (disk full, no permission, its folder gone);
    the command line prints it as `error: ...` and exits 2, like bad input."""


def write_failed(path: str | Path, error: BaseException, what: str = "") -> WriteError:
    """The one-line WriteError of a failed write to `path`, with the system's reason."""
    why = getattr(error, "strerror", None) or str(error).splitlines()[0] or type(error).__name__
    return WriteError(f"cannot write {what + ' ' if what else ''}{path}: {why}")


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


def _new_file_mode() -> int:
    """The permissions a newly created file gets here (0o666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


class Staged:
    """One output written in two steps: to `tmp`, a hidden file beside `path` (same
    suffix, so writers that choose a format by it still do), then `commit` renames it
    onto `path` or `discard` removes it. A target that exists and is not a regular file
    (a device such as /dev/full, a pipe) is written directly: `tmp` is `path` itself.

    Raises:
        WriteError: the folder cannot be made or written in.
    """

    def __init__(self, path: str | Path, what: str = ""):
        self.path, self.what = Path(path), what
        self.direct = self.path.exists() and not self.path.is_file()
        if self.direct:
            self.tmp = self.path
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.",
                                       suffix=self.path.suffix)
            os.close(fd)
        except OSError as e:
            raise write_failed(self.path, e, what) from None
        self.tmp = Path(tmp)

    def commit(self) -> Path:
        """Rename the finished temporary file onto the target (keeping the mode an existing
        target had); WriteError, and nothing left behind, if that fails."""
        if self.direct:
            return self.path
        try:
            mode = self.path.stat().st_mode & 0o7777 if self.path.exists() else _new_file_mode()
            os.chmod(self.tmp, mode)
            os.replace(self.tmp, self.path)
        except OSError as e:
            self.discard()
            raise write_failed(self.path, e, self.what) from None
        return self.path

    def discard(self) -> None:
        """Remove the temporary file (a direct target is left as it is)."""
        if not self.direct:
            self.tmp.unlink(missing_ok=True)

    def failed(self, error: BaseException) -> WriteError:
        """Discard, and the WriteError to raise for `error`."""
        self.discard()
        return write_failed(self.path, error, self.what)


def _write(staged: Staged, data: str | bytes) -> None:
    """Write `data` (text as UTF-8) to a staged file and force it to the disk."""
    with open(staged.tmp, "wb") as f:
        f.write(data.encode() if isinstance(data, str) else data)
        f.flush()
        if not staged.direct:
            os.fsync(f.fileno())


def write_files(files: Mapping[str | Path, str | bytes], what: str = "") -> None:
    """Write every file or none: each goes to a temporary file beside it, and all are
    renamed into place only once all are written (see Staged). WriteError on failure."""
    staged: list[Staged] = []
    try:
        for path, data in files.items():
            staged.append(Staged(path, what))
            try:
                _write(staged[-1], data)
            except OSError as e:
                raise write_failed(path, e, what) from None
        for s in staged:
            s.commit()
    except BaseException:
        for s in staged:  # what is not renamed yet (a renamed one is no longer there)
            s.discard()
        raise
