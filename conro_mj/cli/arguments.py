"""The argument types and options that several command families share: every --seconds,
--seed, --workers, --friction and --catalog, the robot argument, the Ray engine's options,
and the parser whose errors are one line."""

from __future__ import annotations

import argparse
import math

from conro_mj.cli import UsageError
from conro_mj.errors import InputError
from conro_mj.robot import shapes

CATALOG_HELP = "catalog directory (default: the catalog/ beside the conro_mj package)"


class _Parser(argparse.ArgumentParser):
    """Bad options are bad input like any other: one line `error: ...`, exit 2 (argparse
    would print its usage first); --help still shows the usage."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.set_defaults(_prog=self.prog)  # a subcommand's overrides its parent's

    def error(self, message: str):
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but words left over name the subcommand they were given to."""
        parsed, extra = self.parse_known_args(args, namespace)
        if extra:
            where = getattr(parsed, "_prog", self.prog)
            raise UsageError(f"{where}: unrecognized arguments: {' '.join(extra)} "
                             f"(see {where} --help)")
        return parsed


def _seconds(text: str) -> float:
    """argparse type of every --seconds: simulated seconds, finite, > 0, at most MAX_SECONDS."""
    from conro_mj.control.gait import MAX_SECONDS

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and 0 < value <= MAX_SECONDS):
        raise argparse.ArgumentTypeError(
            f"must be simulated seconds in (0, {MAX_SECONDS:g}], got {text}")
    return value


def _finite(text: str) -> float:
    """argparse type of --to and --heading: a finite number."""
    if "_" in text:  # float() would read 1_0 as 10
        raise argparse.ArgumentTypeError(f"not a number: {text!r}")
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def _count(text: str) -> int:
    """argparse type of every --seed and --workers: a non-negative integer."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text}")
    return value


def _positive_int(value: int, flag: str) -> int:
    if value < 1:
        raise UsageError(f"{flag} must be a positive integer, got {value}")
    return value


def _friction(value: float | None) -> float:
    """The --friction option checked (positive, finite); None: the default floor."""
    from conro_mj.robot import module as mod
    from conro_mj.robot.model import check_friction

    if value is None:
        return mod.FLOOR_FRICTION
    try:
        return check_friction(value)
    except InputError as e:
        raise UsageError(f"--{e}") from None


def _probe_address(args) -> None:
    """A cluster --address that does not answer fails now, before any work, in one line."""
    if args.address:
        from conro_mj.runs import engine

        engine.probe(args.address)


def _robot_arg(p) -> None:
    p.add_argument("robot", help="assembly JSON file or robot name "
                   f"({', '.join(shapes.BUILDERS)})")


def _friction_arg(p) -> None:
    from conro_mj.robot import module as mod

    p.add_argument("--friction", type=float, default=None, metavar="F",
                   help="floor sliding friction, a positive number (default "
                   f"{mod.FLOOR_FRICTION}: Delrin on a hard floor, see conro_mj/robot/module.py)")


def _force_arg(p) -> None:
    from conro_mj.topology.enumerate import LIMIT_S

    p.add_argument("--force", action="store_true",
                   help=f"run a size whose enumeration would take more than {LIMIT_S / 60:g} "
                   "min (refused otherwise, with the estimate)")


def _engine_args(p) -> None:
    """Where the runs of a batch go (conro_mj.runs.engine)."""
    p.add_argument("--workers", type=_count, default=None,
                   help="runs at once (default: all CPUs of the Ray instance; 0: one after "
                   "another in this process, without Ray)")
    p.add_argument("--address", default=None, help="join the Ray cluster at this address")
