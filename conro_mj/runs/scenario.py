"""Scenarios: a robot, a duration, a seed and the shape changes that happen during the run.

The JSON form (docs/reconfiguration.md):
    {"robot": "quadruped" | {assembly}, "seconds": 30, "seed": 0,
     "events": [{"at": 8.0, "undock": {"module": 9}},
                {"at": 15.0, "kill": {"module": 3}},
                {"at": 2.0, "dock": {"active": 6, "passive": 1, "port": 3}},
                {"at": 1.0, "merge": {"module": 8}}]}
optionally "loss" (message loss rate), "friction" (the floor's) and "dock_timeout_s". Events
run in time order. A merge names the host's module whose free active face docks onto
another robot of the scene, which the host is not told of (it searches by IR). `load_scenario`
checks them against the dock state they meet, before
anything runs: an unknown module, a latch already open, a port already used, an event for a
module whose power was cut.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from conro_mj.control import catalog as cat
from conro_mj.control.gait import MAX_SECONDS
from conro_mj.errors import InputError, check_int, check_number, check_object, read_json, show
from conro_mj.robot import assembly as asm
from conro_mj.robot import module as mod

__all__ = [
    "DOCK_TIMEOUT_S", "EVENT_KINDS", "Event", "MAX_SECONDS", "SCENARIO_DIR", "Scenario",
    "ScenarioError", "TOP_KEYS", "check_events", "from_dict", "load_scenario", "named",
]

SCENARIO_DIR = cat.CATALOG_DIR / "scenarios"
EVENT_KINDS = ("undock", "dock", "kill", "merge")
DOCK_TIMEOUT_S = 20.0  # simulated seconds a guided approach may take before the dock fails
TOP_KEYS = {"robot", "seconds", "seed", "events", "loss", "friction", "dock_timeout_s",
            "description"}


class ScenarioError(InputError):
    """A scenario that cannot run; the message names the offending entry."""


@dataclass(frozen=True)
class Event:
    """One shape change at run time `at` (s): `kind` undock/kill of `module`, a dock of
    `module`'s active face into port `port` of module `passive`, or a merge of `module`'s
    active face onto whatever other robot it finds."""

    at: float
    kind: str
    module: int
    passive: int | None = None
    port: int | None = None

    def to_json(self) -> dict:
        body = {"module": self.module} if self.kind != "dock" else {
            "active": self.module, "passive": self.passive, "port": self.port}
        return {"at": self.at, self.kind: body}


@dataclass(frozen=True)
class Scenario:
    """A run with shape changes: the scene, how long (simulated s), the seed of the start
    pose and the message loss, and the events in time order."""

    name: str
    assembly: asm.Assembly
    seconds: float
    seed: int = 0
    events: tuple[Event, ...] = ()
    loss: float = 0.0
    friction: float | None = None
    dock_timeout_s: float = DOCK_TIMEOUT_S
    description: str = ""


def _number(value, where: str, low: float = 0.0, strict: bool = False) -> float:
    return check_number(value, where, ScenarioError, low=low, strict=strict)


def _int(value, where: str) -> int:
    return check_int(value, where, ScenarioError)


def _event(raw, where: str) -> Event:
    check_object(raw, where, {"at"}, EVENT_KINDS, ScenarioError)
    kinds = [k for k in raw if k in EVENT_KINDS]
    if len(kinds) != 1:
        raise ScenarioError(f"{where} needs exactly one of {', '.join(EVENT_KINDS)}")
    at = _number(raw["at"], f"{where}.at")
    kind = kinds[0]
    if kind == "dock":
        body = check_object(raw[kind], f"{where}.dock", {"active", "passive", "port"},
                            error=ScenarioError)
        return Event(at, kind, _int(body["active"], f"{where}.dock.active"),
                     _int(body["passive"], f"{where}.dock.passive"),
                     _int(body["port"], f"{where}.dock.port"))
    body = check_object(raw[kind], f"{where}.{kind}", {"module"}, error=ScenarioError)
    return Event(at, kind, _int(body["module"], f"{where}.{kind}.module"))


def from_dict(data, name: str = "scenario", catalog: cat.Catalog | None = None,
              folder: Path | None = None) -> Scenario:
    """Parse and check a scenario; ScenarioError (or AssemblyError for an inline robot,
    prefixed "robot: ") naming the first bad entry. An assembly file named as `robot` is
    looked for beside the scenario (`folder`) before the working directory."""
    check_object(data, name, {"robot", "seconds"}, TOP_KEYS, ScenarioError)
    robot = data["robot"]
    if isinstance(robot, str):
        catalog = cat.load_catalog() if catalog is None else catalog
        beside = None if folder is None else Path(folder) / robot
        if beside is not None and not Path(robot).is_absolute() and beside.is_file():
            robot = str(beside)
        assembly = cat.robot_assembly(robot, catalog, "robot")
    elif isinstance(robot, dict):
        try:
            assembly = asm.from_dict(robot)
        except asm.AssemblyError as e:
            raise asm.AssemblyError(f"robot: {e}") from None
    else:
        raise ScenarioError(f"{name}: robot must be a name or an assembly, got {show(robot)}")
    seconds = _number(data["seconds"], "seconds", strict=True)
    if seconds > MAX_SECONDS:
        raise ScenarioError(f"seconds must be at most {MAX_SECONDS:g} (simulated), got "
                            f"{seconds:g}")
    seed = _int(data.get("seed", 0), "seed")
    if seed < 0:
        raise ScenarioError(f"seed must be a non-negative integer, got {seed}")
    loss = _number(data.get("loss", 0.0), "loss")
    if loss >= 1:
        raise ScenarioError(f"loss must be below 1, got {loss:g}")
    friction = data.get("friction")
    if friction is not None:
        friction = _number(friction, "friction", strict=True)
    timeout = _number(data.get("dock_timeout_s", DOCK_TIMEOUT_S), "dock_timeout_s", strict=True)
    raw = data.get("events", [])
    if not isinstance(raw, list):
        raise ScenarioError("events must be a list")
    events = [(_event(e, f"events[{i}]"), i) for i, e in enumerate(raw)]
    events.sort(key=lambda ei: (ei[0].at, ei[1]))  # time order; ties keep file order
    check_events(assembly, [e for e, _ in events], [i for _, i in events], seconds)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"description must be a string, got {show(description)}")
    return Scenario(name, assembly, seconds, seed, tuple(e for e, _ in events), loss, friction,
                    timeout, description)


def check_events(assembly: asm.Assembly, events: list[Event], index: list[int],
                 seconds: float) -> None:
    """Play the events against the dock state they meet; ScenarioError for the first that
    cannot happen (unknown module, latch already open or closed, port in use, dead module)."""
    ids = set(assembly.ids) | {s.id for s in assembly.spare}
    latched = {d.active: (d.passive, d.port) for d in assembly.docks}
    used = {(d.passive, d.port) for d in assembly.docks}
    cable = None if assembly.host is None else (assembly.host.module, assembly.host.port)
    dead: set[int] = set()
    for e, i in zip(events, index, strict=True):
        where = f"events[{i}] ({e.kind} at {e.at:g} s)"
        if e.at >= seconds:
            raise ScenarioError(f"{where}: at {e.at:g} s is not within the run's {seconds:g} s")
        for m in (e.module, e.passive):
            if m is not None and m not in ids:
                raise ScenarioError(f"{where}: module {show(m)} is not in the scene")
            if m is not None and m in dead:
                raise ScenarioError(f"{where}: module {m} has no power since an earlier kill")
        if e.kind == "undock" and e.module not in latched:
            raise ScenarioError(f"{where}: module {e.module}'s latch is already open")
        if e.kind == "undock":
            used.discard(latched.pop(e.module))
        elif e.kind == "merge":
            if len(_parts(ids, latched)) < 2:
                raise ScenarioError(f"{where}: the scene holds no other robot to merge with "
                                    "then (add another robot, `place`, or a free module, "
                                    "`spare`)")
            if e.module in latched:
                raise ScenarioError(f"{where}: module {e.module}'s latch is already closed")
            latched[e.module] = (None, None)  # onto a face found during the run
        elif e.kind == "kill":
            dead.add(e.module)
        else:
            if e.port not in mod.PASSIVE_PORTS:
                raise ScenarioError(f"{where}: port {show(e.port)} is not a passive port "
                                    f"{list(mod.PASSIVE_PORTS)}")
            if e.module == e.passive:
                raise ScenarioError(f"{where}: module {e.module} cannot dock into itself")
            if e.module in latched:
                raise ScenarioError(f"{where}: module {e.module}'s latch is already closed")
            if (e.passive, e.port) == cable:
                raise ScenarioError(f"{where}: port {e.port} of module {e.passive} holds the "
                                    "host cable")
            if (e.passive, e.port) in used:
                raise ScenarioError(f"{where}: port {e.port} of module {e.passive} is already "
                                    "used")
            latched[e.module] = (e.passive, e.port)
            used.add((e.passive, e.port))


def _parts(ids: set[int], latched: dict) -> list[set[int]]:
    """The separate robots of the scene as the docks then latched join them."""
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(ids)
    g.add_edges_from((a, p) for a, (p, _) in latched.items() if p is not None)
    return list(nx.connected_components(g))


def named() -> list[str]:
    """The scenarios shipped in catalog/scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.json"))


def load_scenario(what: str, catalog: cat.Catalog | None = None,
                  overrides: dict | None = None) -> Scenario:
    """A scenario file, or the name of a shipped one; `overrides` replace its top-level
    keys (e.g. a shorter `seconds` or another `seed`) before it is checked."""
    path = Path(what)
    if path.suffix.lower() != ".json" and not path.exists():
        if what not in named():
            raise ScenarioError(f"{what!r} is neither a scenario file nor a shipped scenario "
                                f"({', '.join(named())})")
        path = SCENARIO_DIR / f"{what}.json"
    data = read_json(path, ScenarioError)
    if overrides and isinstance(data, dict):
        data = {**data, **overrides}
    return from_dict(data, path.stem, catalog, path.parent)
