"""The `conro-mj` command line: thin subcommands over the package's public functions.

Exit codes: 0 success, 2 bad input (an InputError: bad file, unknown name, invalid assembly,
bad option or output path; or stdout that cannot be written), 3 unknown configuration, 4
physics diverged, 130 interrupted (Ctrl-C), 141 stdout's reader went away (a broken pipe).
Any other exception is a bug: it shows its traceback (exit 1).

This module is the public face and the run around a command (exit codes, Ctrl-C, Ray and
MuJoCo's warnings); each family of commands is a module with its handlers (`cmd_*`) and a
`register(subparsers)` that adds its subcommands: `build` (assemble, discover, identify),
`walk`, `search` (tune, learn, atlas), `catalog` (enumerate, catalog), `reconfigure` and
`sweep`. `arguments` holds the option types and options they share.
"""

from __future__ import annotations

import argparse
import errno
import os
import signal
import sys

from conro_mj.errors import InputError
from conro_mj.physics.sim import PhysicsDiverged
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Assembly

__all__ = [
    "EXIT_BAD_INPUT", "EXIT_BROKEN_PIPE", "EXIT_DIVERGED", "EXIT_INTERRUPTED", "EXIT_UNKNOWN",
    "UsageError", "build_parser", "console", "main", "robot_from_arg",
]

EXIT_BAD_INPUT = 2
EXIT_UNKNOWN = 3
EXIT_DIVERGED = 4
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report a Ctrl-C
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: the reader of stdout went away (`| head`)
_STDOUT_FAILURES = (errno.ENOSPC, errno.EIO, errno.EFBIG, errno.EDQUOT)


class UsageError(InputError):
    """Bad input from the command line; printed as `error: ...`, exit 2."""


def robot_from_arg(name_or_file: str) -> Assembly:
    """A builder name (quadruped, snake6, ...) or a path to an assembly JSON file."""
    robot = shapes.builder_or_file(name_or_file)
    if robot is not None:
        return robot
    raise UsageError(
        f"{name_or_file!r} is neither a robot name ({', '.join(shapes.BUILDERS)}) nor a file"
    )


def build_parser() -> argparse.ArgumentParser:
    # (imported here: the families import UsageError, _decided, ... from this module)
    from conro_mj.cli import build, catalog, reconfigure, search, sweep, walk
    from conro_mj.cli.arguments import _Parser

    p = _Parser(
        prog="conro-mj",
        description="Conro modular robots in MuJoCo: assemble a robot, let it discover its "
        "configuration over infrared links, identify it against the catalog, and walk it.",
        epilog="Exit codes: 0 ok, 1 a bug (with its traceback), 2 bad input (one line: "
        "error: ...), 3 unknown configuration, 4 physics diverged, 130 interrupted (Ctrl-C).",
    )
    subparsers = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for family in (build, walk, search, catalog, reconfigure, sweep):  # the order of --help
        family.register(subparsers)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command (argv: the words after `conro-mj`, default sys.argv's) and return
    its exit code. A Ctrl-C once the result is printed is ignored until main returns (the
    run finished: exit 0); then the caller's SIGINT handler is back."""
    previous = signal.getsignal(signal.SIGINT)
    try:
        return _run(argv)
    finally:
        if _in_main_thread() and previous is not None:
            signal.signal(signal.SIGINT, previous)


def console() -> None:
    """The `conro-mj` console script: main, and the process ends with SIGINT still ignored
    after the result, so a Ctrl-C while it exits cannot turn a finished run into 130. After
    a recording failed to write and rerun's writer is stuck, it ends without exit handlers
    (they would wait for that writer)."""
    code = _run(None)
    record = sys.modules.get("conro_mj.runs.record")
    if record is not None and record.writer_stuck():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _run(argv: list[str] | None) -> int:
    """The command's exit code; Ray (if a command started it) stopped before returning, so
    no Ray process outlives the command, interrupted or not."""
    import mujoco

    # MuJoCo's own warning line would come before ours: a divergence is reported once, by
    # Sim.check, from the warning counters MuJoCo keeps whatever prints them
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        return _main(argv)
    finally:
        mujoco.set_mju_user_warning(previous)
        if "ray" in sys.modules:
            from conro_mj.runs import engine

            if engine.started():
                engine.stop()


def _decided() -> None:
    """No more KeyboardInterrupts in this command: the outcome is decided (the result about
    to be printed, or the interruption itself reported); only the clean-up is left. Called
    before the result's first line, so a Ctrl-C that follows a line the user has seen cannot
    report the finished run as interrupted (stdout may be unbuffered)."""
    if _in_main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _main(argv: list[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "catalog", None) is None and hasattr(args, "catalog"):
            from conro_mj.control.catalog import CATALOG_DIR

            args.catalog = CATALOG_DIR
        code = args.func(args)
        _decided()  # (again, for commands that print as they go)
        sys.stdout.flush()
        return code
    except InputError as e:  # only input errors; anything else is a bug and shows itself
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PhysicsDiverged as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_DIVERGED
    except KeyboardInterrupt:  # recordings and videos are closed by their `finally`s
        _decided()
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # stop quietly, as a pipe's writer does when the reader leaves
        _discard_stdout()
        return EXIT_BROKEN_PIPE
    except OSError as e:  # files are written whole or refused (InputError): here stdout
        if e.errno not in _STDOUT_FAILURES:
            raise
        _discard_stdout()
        print(f"error: cannot write the output: {e.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _discard_stdout() -> None:
    """Point stdout at the null device, so the interpreter's flush at exit cannot fail on
    the output that could not be written."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (OSError, ValueError):  # no file descriptor (a captured stdout)
        pass
