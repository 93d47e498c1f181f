"""The one exception root for bad input: the command line turns it (and only it) into
`error: ...` and exit 2; anything else escaping is a bug and shows its traceback.

Its kinds, each beside what it checks: AssemblyError (robot/assembly.py), CatalogError
(control/catalog.py), LatchError (physics/latches.py), ScenarioError (runs/scenario.py),
SpecError (runs/sweep.py), UsageError (cli/__init__.py) and WriteError (paths.py: an
output that could not be written, disk full or no permission, is reported as bad input is).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable

__all__ = ["InputError", "check_int", "check_number", "check_object", "read_json", "show"]


class InputError(ValueError):
    """Input (a file, an option, a spec, a parameter) that the package refuses; the
    message is one line naming what is wrong."""


def read_json(path, error: type[InputError] = InputError, name: str | None = None):
    """The JSON value in a file; `error` (an InputError type) with one line saying why not:
    unreadable, empty, not UTF-8, not JSON, or nested too deeply. `name` is how the file is
    called in messages (default: the path)."""
    from pathlib import Path

    path = Path(path)
    name = str(path) if name is None else name
    try:
        text = path.read_text(encoding="utf-8-sig")  # (a byte-order mark is allowed)
    except IsADirectoryError:
        raise error(f"{name} is a directory, not a JSON file") from None
    except OSError as e:
        raise error(f"cannot read {name}: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise error(f"{name}: not UTF-8 text (byte {e.start})") from None
    if not text.strip():
        raise error(f"{name} is empty")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{name}: not valid JSON ({e.msg} at line {e.lineno})") from None
    except RecursionError:
        raise error(f"{name}: JSON nested too deeply") from None
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        why = str(e).splitlines()[0]
        if "integer string conversion" in why:
            why = f"an integer of more than {sys.get_int_max_str_digits()} digits"
        raise error(f"{name}: unreadable JSON value ({why})") from None


def check_object(value, where: str, required: Iterable[str], optional: Iterable[str] = (),
                 error: type[InputError] = InputError) -> dict:
    """`value` itself if it is a JSON object holding every `required` key and no key outside
    `required` and `optional`; else `error` (an InputError type) naming `where` and the first
    offending key in sorted order: "... must be an object, got ...", "... is missing key 'k'"
    (checked first), "... has unknown key 'k'". Shared by the assembly and scenario parsers."""
    if not isinstance(value, dict):
        raise error(f"{where} must be an object, got {show(value)}")
    required, optional = set(required), set(optional)
    missing = sorted(required - value.keys())
    if missing:
        raise error(f"{where} is missing key {show(missing[0])}")
    unknown = sorted(value.keys() - required - optional)
    if unknown:
        raise error(f"{where} has unknown key {show(unknown[0])}")
    return value


def check_number(value, where: str, error: type[InputError] = InputError, *,
                 low: float | None = None, strict: bool = False) -> float:
    """`value` as a float if it is a finite number (not a bool; an integer too large for a
    float is not finite), at least `low` (above it if `strict`); else `error` naming `where`:
    "... must be a finite number[ >= low]", or "a positive finite number" for > 0."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    try:
        ok = ok and math.isfinite(value)
    except OverflowError:
        ok = False
    if ok and low is not None:
        ok = value > low if strict else value >= low
    if not ok:
        if low is None:
            kind = "a finite number"
        elif low == 0 and strict:
            kind = "a positive finite number"
        else:
            kind = f"a finite number {'>' if strict else '>='} {low:g}"
        raise error(f"{where} must be {kind}, got {show(value)}")
    return float(value)


def check_int(value, where: str, error: type[InputError] = InputError) -> int:
    """`value` if it is an integer (not a bool); else `error` naming `where`."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise error(f"{where} must be an integer, got {show(value)}")
    return value


def show(value) -> str:
    """A value as an error message shows it: its repr, shortened (long strings, big lists,
    deep nesting, huge numbers), so a message stays one readable line."""
    import reprlib

    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxdict, r.maxstring, r.maxlong, r.maxother = 2, 4, 3, 40, 40, 40
    text = r.repr(value)
    return text if len(text) <= 80 else text[:76] + " ..."
