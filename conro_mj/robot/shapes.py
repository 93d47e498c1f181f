"""Builders for the standard Conro robots, each taking custom module IDs.

An enumerated tree becomes an assembly with `conro_mj.topology.enumerate.from_configuration`
(it needs the canonical order, which is topology's).
"""

from __future__ import annotations

from collections.abc import Sequence

from conro_mj.errors import check_int
from conro_mj.robot.assembly import Assembly, AssemblyError, Dock, Host, ModuleSpec, validate
from conro_mj.robot.configuration import BELLY_DOWN

__all__ = ["BUILDERS", "HostSpec", "builder_or_file", "hexapod", "loop", "quadruped", "snake"]

HostSpec = tuple[int, int] | None  # (module id, port) or no host


def _ids(ids: Sequence[int] | None, n: int, default: Sequence[int], name: str) -> list[int]:
    ids = list(default if ids is None else ids)
    if len(ids) != n:
        raise AssemblyError(f"{name} needs {n} module ids, got {len(ids)}")
    return ids


def _make(ids, docks, host: HostSpec, joints=None) -> Assembly:
    a = Assembly(
        modules=tuple(ModuleSpec(i) for i in ids),
        docks=tuple(docks),
        host=None if host is None else Host(*host),
        joints=joints or {},
    )
    validate(a)
    return a


def snake(n: int, ids: Sequence[int] | None = None, host: HostSpec | str = "tail") -> Assembly:
    """A chain: module k's active port 1 into port 3 of module k+1 (head = last module).

    The host cable goes by default into port 3 of the first module (the tail end).
    """
    if check_int(n, "a snake's number of modules", AssemblyError) < 1:
        raise AssemblyError(f"snake needs at least 1 module, got {n}")
    ids = _ids(ids, n, range(1, n + 1), "snake")
    docks = [Dock(ids[k], ids[k + 1], 3, BELLY_DOWN) for k in range(n - 1)]
    if host == "tail":
        host = (ids[0], 3)
    return _make(ids, docks, host)


def quadruped(
    ids: Sequence[int] = (2, 7, 3, 9, 1, 5), host: HostSpec = (2, 3)
) -> Assembly:
    """The paper's Fig. 9 quadruped: two spine modules and four legs.

    ids = (rear spine, front spine, front leg on port 2, front leg on port 4,
    rear leg on port 2, rear leg on port 4). The rear spine's port 1 enters the front
    spine's port 3; legs dock their port 1 into the spines' side ports 2 and 4.
    """
    rear, front, fl2, fl4, rl2, rl4 = _ids(ids, 6, ids, "quadruped")
    docks = [
        Dock(rear, front, 3),
        Dock(fl2, front, 2),
        Dock(fl4, front, 4),
        Dock(rl2, rear, 2),
        Dock(rl4, rear, 4),
    ]
    return _make([rear, front, fl2, fl4, rl2, rl4], docks, host)


def hexapod(
    ids: Sequence[int] | None = None, host: HostSpec | str = "rear"
) -> Assembly:
    """Three spine modules (rear, middle, front) and six legs on their side ports.

    ids = (rear, middle, front, then per spine module from rear to front the legs on
    ports 2 and 4). Host by default on port 3 of the rear spine module.
    """
    ids = _ids(ids, 9, range(1, 10), "hexapod")
    spine, legs = ids[:3], ids[3:]
    docks = [Dock(spine[0], spine[1], 3), Dock(spine[1], spine[2], 3)]
    for k, s in enumerate(spine):
        docks += [Dock(legs[2 * k], s, 2), Dock(legs[2 * k + 1], s, 4)]
    if host == "rear":
        host = (spine[0], 3)
    return _make(ids, docks, host)


def loop(
    n: int, ids: Sequence[int] | None = None, host: HostSpec | str = "side"
) -> Assembly:
    """A closed ring standing upright: a snake of n whose head docks into its tail's port 3.

    Every pitch joint bends by 360/n degrees so the ring closes (n >= 4 keeps the bend
    within the joint range). The host goes on port 2 of the first module by default.
    """
    if check_int(n, "a loop's number of modules", AssemblyError) < 4:
        raise AssemblyError(f"a loop needs at least 4 modules to close, got {n}")
    ids = _ids(ids, n, range(1, n + 1), "loop")
    docks = [Dock(ids[k], ids[(k + 1) % n], 3) for k in range(n)]
    joints = {i: {"yaw": 0.0, "pitch": -360.0 / n} for i in ids}
    if host == "side":
        host = (ids[0], 2)
    return _make(ids, docks, host, joints)


BUILDERS = {
    "snake6": lambda: snake(6),
    "snake8": lambda: snake(8),
    "quadruped": quadruped,
    "hexapod": hexapod,
    "loop6": lambda: loop(6),
    "loop8": lambda: loop(8),
}


def builder_or_file(name_or_file) -> Assembly | None:
    """The robot a builder's name makes (BUILDERS), or the assembly file at that path (one
    ending in .json, or one that exists); None when it is neither (callers say so in their
    own words)."""
    from pathlib import Path

    from conro_mj.robot.assembly import load_assembly

    if name_or_file in BUILDERS:
        return BUILDERS[name_or_file]()
    path = Path(name_or_file)
    if path.suffix.lower() == ".json" or path.exists():
        return load_assembly(path)
    return None
