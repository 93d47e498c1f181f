"""Progress bars on stderr, shown only when stderr is a terminal: a log file or a pipe gets
no carriage-return clutter. Every bar of the package (enumerate, walk, sweep, video) is
made here."""

from __future__ import annotations

import sys

__all__ = ["bar", "on_terminal"]


def on_terminal() -> bool:
    """True when stderr is an interactive terminal (the only place a bar is drawn)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


def bar(total: float, desc: str, enabled: bool = True, **kwargs):
    """A tqdm bar on stderr; disabled (draws nothing) unless `enabled` and on a terminal."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, disable=not (enabled and on_terminal()),
                **kwargs)
