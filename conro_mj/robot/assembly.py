"""Assemblies: which module's active port is docked into which passive port, as a plan.

An Assembly is plain data loaded from (and saved to) the JSON format documented in the
README. `validate` refuses anything that cannot be built, with one message naming the
offending entry; `AssemblyError` carries it. A scene may hold several separate robots (what a
run that undocks produces): `robots` splits it; only one of them can be on the host cable.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from conro_mj.errors import InputError, check_int, check_number, check_object, read_json, show
from conro_mj.robot import geometry
from conro_mj.robot import module as mod
from conro_mj.robot.configuration import BELLY_DOWN, ORIENTATIONS, Configuration, Connection

__all__ = [
    "DEFAULT_TYPE", "LOOP_ANGLE_TOLERANCE_DEG", "LOOP_POSITION_TOLERANCE", "MODULE_TYPES",
    "SPARE_RANGE", "Assembly", "AssemblyError", "Dock", "Host", "ModuleSpec", "Placement", "Spare",
    "from_dict", "load_assembly", "robot_of", "robots", "validate",
]

DEFAULT_TYPE = mod.DEFAULT_TYPE
MODULE_TYPES = (DEFAULT_TYPE,)  # module types the model generator can build
LOOP_POSITION_TOLERANCE = 0.001  # m: a loop-closing dock must meet within 1 mm ...
LOOP_ANGLE_TOLERANCE_DEG = 1.0  # ... and 1 degree
SPARE_RANGE = 100.0  # m: a spare module lies within this of the origin (keeps physics finite)


class AssemblyError(InputError):
    """An assembly that cannot be built; the message names the offending entry."""


@dataclass(frozen=True)
class ModuleSpec:
    id: int
    type: str = DEFAULT_TYPE


@dataclass(frozen=True)
class Dock:
    """Port 1 of module `active` docked into port `port` (2, 3, 4) of module `passive`."""

    active: int
    passive: int
    port: int
    orientation: str = BELLY_DOWN


@dataclass(frozen=True)
class Host:
    """The external computer (ID 0) on a cable to port `port` of module `module`."""

    module: int
    port: int


@dataclass(frozen=True)
class Spare:
    """A free module lying in the scene, not docked: world position (m), Euler xyz (deg)."""

    id: int
    position: tuple[float, float, float]
    euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    type: str = DEFAULT_TYPE


@dataclass(frozen=True)
class Placement:
    """Where a separate robot of a scene lies: the robot holding `module`, resting as it
    would alone, turned `heading_deg` counter-clockwise about the vertical through its centre
    (the mean of its modules' positions), that centre at `position` (x, y in m; the host's
    robot is centred on the origin). Robots not placed lie beside the host's (model.layout)."""

    module: int
    position: tuple[float, float]
    heading_deg: float = 0.0


@dataclass(frozen=True)
class Assembly:
    """A robot plan: which module's active port is docked into which passive port.

    Attributes:
        modules: the modules (id, type), docked or not.
        docks: active module, passive module, its port (2, 3 or 4), orientation.
        host: the port holding the host computer's cable, or None.
        joints: module id -> {"yaw": deg, "pitch": deg} initial angles.
        spare: free modules lying in the scene (id, position).
        euler_deg: turns the whole robot (e.g. [180, 0, 0] lays it on its back).
        place: where separate robots of the scene lie (Placement; not the host's robot).

    Made by `load_assembly`, `from_dict` or the builders in `shapes`, which validate it;
    AssemblyError names the entry when they cannot.
    """

    modules: tuple[ModuleSpec, ...]
    docks: tuple[Dock, ...] = ()
    host: Host | None = None
    joints: dict[int, dict[str, float]] = field(default_factory=dict)
    spare: tuple[Spare, ...] = ()
    euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    place: tuple[Placement, ...] = ()

    @property
    def ids(self) -> list[int]:
        return [m.id for m in self.modules]

    def configuration(self) -> Configuration:
        """The plan's topology as plain data (docked modules only), anchored at the host."""
        return Configuration(
            modules={m.id: m.type for m in self.modules},
            connections=tuple(
                Connection(d.active, mod.ACTIVE_PORT, d.passive, d.port, d.orientation)
                for d in self.docks
            ),
            anchor=None if self.host is None else (self.host.module, self.host.port),
        )

    def joint_angles(self) -> dict[int, tuple[float, float]]:
        """Initial (yaw, pitch) in radians per module (straight when not given)."""
        return {
            m: (math.radians(a.get("yaw", 0.0)), math.radians(a.get("pitch", 0.0)))
            for m, a in self.joints.items()
        }

    def to_json(self) -> dict:
        """The JSON form (see README); `from_dict` reads it back."""
        d: dict = {
            "modules": [
                {"id": m.id} if m.type == DEFAULT_TYPE else {"id": m.id, "type": m.type}
                for m in self.modules
            ],
            "docks": [
                {"active": k.active, "passive": k.passive, "port": k.port,
                 "orientation": k.orientation}
                for k in self.docks
            ],
        }
        if self.host:
            d["host"] = {"module": self.host.module, "port": self.host.port}
        if self.joints:
            d["joints"] = {str(k): dict(v) for k, v in self.joints.items()}
        if self.spare:
            d["spare"] = [
                {"id": s.id, "position": list(s.position), "euler_deg": list(s.euler_deg)}
                | ({} if s.type == DEFAULT_TYPE else {"type": s.type})
                for s in self.spare
            ]
        if any(self.euler_deg):
            d["euler_deg"] = list(self.euler_deg)
        if self.place:
            d["place"] = [{"module": p.module, "position": list(p.position),
                           "heading_deg": p.heading_deg} for p in self.place]
        return d

    def to_dict(self) -> dict:
        """Deprecated: the old name of `to_json`, kept for code outside the package."""
        return self.to_json()

    def save(self, path: str | Path) -> None:
        """Write the assembly as JSON, whole or not at all (WriteError if a write fails)."""
        from conro_mj.paths import write_files

        write_files({path: json.dumps(self.to_json(), indent=1) + "\n"})


# --- Parsing ----------------------------------------------------------------------------

TOP_KEYS = {"modules", "docks", "host", "joints", "spare", "euler_deg", "place"}


def _int(value, where: str) -> int:
    return check_int(value, where, AssemblyError)


def _num(value, where: str) -> float:
    return check_number(value, where, AssemblyError)


def _vec3(value, where: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise AssemblyError(f"{where} must be a list of 3 numbers, got {show(value)}")
    return tuple(_num(v, f"{where}[{i}]") for i, v in enumerate(value))


def _type(value, where: str) -> str:
    if not isinstance(value, str):
        raise AssemblyError(f"{where} must be a string, got {show(value)}")
    if value not in MODULE_TYPES:
        raise AssemblyError(f"{where} {show(value)} is not a known module type {MODULE_TYPES}")
    return value


def from_dict(data) -> Assembly:
    """Parse and validate the JSON form; raises AssemblyError naming the bad entry."""
    if isinstance(data, dict) and "modules" not in data and {"assembly", "gait"} <= set(data):
        name = data.get("name")
        raise AssemblyError("this is a catalog entry, not an assembly: name it "
                            + (f"({name!r}) " if isinstance(name, str) else "")
                            + "instead, or use the object under its 'assembly' key")
    data = check_object(data, "assembly", {"modules"}, TOP_KEYS - {"modules"}, error=AssemblyError)
    if not isinstance(data["modules"], list):
        raise AssemblyError("modules must be a list")
    modules = []
    for i, m in enumerate(data["modules"]):
        m = check_object(m, f"modules[{i}]", {"id"}, {"type"}, error=AssemblyError)
        modules.append(
            ModuleSpec(_int(m["id"], f"modules[{i}].id"),
                       _type(m.get("type", DEFAULT_TYPE), f"modules[{i}].type"))
        )
    docks_raw = data.get("docks", [])
    if not isinstance(docks_raw, list):
        raise AssemblyError("docks must be a list")
    docks = []
    for i, k in enumerate(docks_raw):
        where = f"docks[{i}]"
        k = check_object(k, where, {"active", "passive", "port"}, {"orientation", "active_port"},
                         error=AssemblyError)
        orientation = k.get("orientation", BELLY_DOWN)
        if orientation not in ORIENTATIONS:
            raise AssemblyError(
                f"{where}.orientation must be 'belly-down' or 'belly-up', got {show(orientation)}"
            )
        if "active_port" in k and _int(k["active_port"], f"{where}.active_port") != 1:
            raise AssemblyError(
                f"{where}: a dock is port 1 (active) into port 2, 3 or 4; "
                f"active_port {k['active_port']} is not 1"
            )
        docks.append(Dock(_int(k["active"], f"{where}.active"),
                          _int(k["passive"], f"{where}.passive"),
                          _int(k["port"], f"{where}.port"), orientation))
    host = None
    if data.get("host") is not None:
        h = check_object(data["host"], "host", {"module", "port"}, (), error=AssemblyError)
        host = Host(_int(h["module"], "host.module"), _int(h["port"], "host.port"))
    joints = {}
    raw_joints = data.get("joints", {})
    if not isinstance(raw_joints, dict):
        raise AssemblyError("joints must be an object of module id -> {yaw, pitch}")
    for key, angles in raw_joints.items():
        if not (key.isascii() and key.isdigit() and str(int(key)) == key):
            raise AssemblyError(f"joints key {show(key)} is not a module id")
        mid = int(key)
        angles = check_object(angles, f"joints[{key}]", (), mod.JOINTS, error=AssemblyError)
        joints[mid] = {j: _num(v, f"joints[{key}].{j}") for j, v in angles.items()}
    spare_raw = data.get("spare", [])
    if not isinstance(spare_raw, list):
        raise AssemblyError("spare must be a list")
    spares = []
    for i, s in enumerate(spare_raw):
        s = check_object(s, f"spare[{i}]", {"id", "position"}, {"euler_deg", "type"},
                         error=AssemblyError)
        spares.append(Spare(_int(s["id"], f"spare[{i}].id"),
                            _vec3(s["position"], f"spare[{i}].position"),
                            _vec3(s.get("euler_deg", [0, 0, 0]), f"spare[{i}].euler_deg"),
                            _type(s.get("type", DEFAULT_TYPE), f"spare[{i}].type")))
    euler = _vec3(data.get("euler_deg", [0, 0, 0]), "euler_deg")
    place_raw = data.get("place", [])
    if not isinstance(place_raw, list):
        raise AssemblyError("place must be a list")
    place = []
    for i, p in enumerate(place_raw):
        p = check_object(p, f"place[{i}]", {"module", "position"}, {"heading_deg"},
                         error=AssemblyError)
        xy = p["position"]
        if not isinstance(xy, list) or len(xy) != 2:
            raise AssemblyError(f"place[{i}].position must be [x, y] (m), got {show(xy)}")
        place.append(Placement(_int(p["module"], f"place[{i}].module"),
                               (_num(xy[0], f"place[{i}].position[0]"),
                                _num(xy[1], f"place[{i}].position[1]")),
                               _num(p.get("heading_deg", 0.0), f"place[{i}].heading_deg")))
    assembly = Assembly(tuple(modules), tuple(docks), host, joints, tuple(spares), euler,
                        tuple(place))
    validate(assembly)
    return assembly


def load_assembly(path: str | Path) -> Assembly:
    """Read and validate an assembly JSON file.

    Args:
        path: the JSON file (README, "Assembly files").

    Returns:
        The validated Assembly.

    Raises:
        AssemblyError: the file is missing, not JSON, or not a valid assembly (the message
            names the file and the entry).
    """
    raw = read_json(Path(path), AssemblyError)
    try:
        return from_dict(raw)
    except AssemblyError as e:
        raise AssemblyError(f"{path}: {e}") from None


# --- Validation -------------------------------------------------------------------------


def validate(a: Assembly) -> None:
    """Raise AssemblyError for the first problem found, naming the entry."""
    if not a.modules:
        raise AssemblyError("modules is empty: an assembly needs at least one module")
    seen: set[int] = set()
    for i, m in enumerate(a.modules):
        _check_id(m.id, f"modules[{i}]", seen)
    for i, s in enumerate(a.spare):
        _check_id(s.id, f"spare[{i}]", seen)
        if max(abs(x) for x in s.position) > SPARE_RANGE or s.position[2] < 0:
            raise AssemblyError(f"spare[{i}].position {list(s.position)} must lie within "
                                f"{SPARE_RANGE:g} m of the origin, not below the floor (z >= 0)")
    ids = set(a.ids)
    used: dict[tuple[int, int], str] = {}

    def use(module: int, port: int, what: str) -> None:
        if (module, port) in used:
            raise AssemblyError(
                f"{what}: port {port} of module {module} is already used by {used[module, port]}"
            )
        used[module, port] = what

    for i, d in enumerate(a.docks):
        where = f"docks[{i}]"
        for role, m in (("active", d.active), ("passive", d.passive)):
            if m not in ids:
                raise AssemblyError(f"{where}.{role}: module {m} is not in modules")
        if not 1 <= d.port <= 4:
            raise AssemblyError(f"{where}.port {d.port} is outside 1-4")
        if d.port == mod.ACTIVE_PORT:
            raise AssemblyError(
                f"{where}: a dock is port 1 (active) into port 2, 3 or 4, not into port 1"
            )
        if d.active == d.passive:
            raise AssemblyError(f"{where}: module {d.active} cannot dock into itself")
        use(d.active, mod.ACTIVE_PORT, where)
        use(d.passive, d.port, where)
    if a.host is not None:
        if a.host.module not in ids:
            raise AssemblyError(f"host.module: module {a.host.module} is not in modules")
        if not 1 <= a.host.port <= 4:
            raise AssemblyError(f"host.port {a.host.port} is outside 1-4")
        use(a.host.module, a.host.port, "host")
    _check_place(a)
    for m, angles in a.joints.items():
        if m not in ids:
            raise AssemblyError(f"joints[{m}]: module {m} is not in modules")
        for j, deg in angles.items():
            lo, hi = mod.JOINT_RANGE_DEG[j]
            if not lo <= deg <= hi:
                raise AssemblyError(
                    f"joints[{m}].{j} = {deg} deg is outside the joint range [{lo}, {hi}]"
                )
    _check_geometry(a)


def _check_place(a: Assembly) -> None:
    """Each placement names a module of a separate robot (not the host's), one per robot,
    within SPARE_RANGE of the origin."""
    if not a.place:
        return
    parts = robots(a)
    robot_of_module = {m: k for k, ids in enumerate(parts) for m in ids}
    placed: dict[int, int] = {}
    for i, p in enumerate(a.place):
        where = f"place[{i}]"
        if p.module not in robot_of_module:
            raise AssemblyError(f"{where}.module: module {p.module} is not in modules")
        k = robot_of_module[p.module]
        if k == 0:
            raise AssemblyError(f"{where}.module: module {p.module} is on the first robot "
                                f"(the host's), which lies at the origin; place the others")
        if k in placed:
            raise AssemblyError(f"{where}: module {p.module}'s robot is already placed by "
                                f"place[{placed[k]}]")
        placed[k] = i
        if max(abs(x) for x in p.position) > SPARE_RANGE:
            raise AssemblyError(f"{where}.position {list(p.position)} must lie within "
                                f"{SPARE_RANGE:g} m of the origin")


def _check_id(mid: int, where: str, seen: set[int]) -> None:
    if mid == 0:
        raise AssemblyError(f"{where}.id 0 is reserved for the host")
    if mid < 0:
        raise AssemblyError(f"{where}.id {mid} is negative")
    if mid > mod.MAX_MODULE_ID:
        raise AssemblyError(f"{where}.id {mid} is above {mod.MAX_MODULE_ID}, the largest id "
                            f"the {mod.ID_BYTES}-byte ID field can carry")
    if mid in seen:
        raise AssemblyError(f"{where}.id {mid} is a duplicate module id")
    seen.add(mid)


def robots(a: Assembly) -> list[list[int]]:
    """The separate robots of a scene (connected by docks), each as its module ids in file
    order: the host's robot first (else the first module's), the others by their first
    module's place in `modules`."""
    neighbours: dict[int, set[int]] = {m: set() for m in a.ids}
    for d in a.docks:
        neighbours[d.active].add(d.passive)
        neighbours[d.passive].add(d.active)
    first = a.ids[0] if a.host is None else a.host.module
    starts = [first] + [m for m in a.ids if m != first]
    place = {m: i for i, m in enumerate(a.ids)}
    parts, seen = [], set()
    for start in starts:
        if start in seen:
            continue
        reached, stack = {start}, [start]
        while stack:
            for n in neighbours[stack.pop()] - reached:
                reached.add(n)
                stack.append(n)
        seen |= reached
        parts.append(sorted(reached, key=place.__getitem__))
    return parts


def robot_of(a: Assembly, ids: list[int]) -> Assembly:
    """The part of a scene made of modules `ids` (one robot of `robots(a)`), as an assembly:
    their docks and joints, the host if it is on them, no spares, the scene's turn."""
    keep = set(ids)
    return Assembly(
        modules=tuple(m for m in a.modules if m.id in keep),
        docks=tuple(d for d in a.docks if d.active in keep),
        host=a.host if a.host is not None and a.host.module in keep else None,
        joints={m: j for m, j in a.joints.items() if m in keep},
        euler_deg=a.euler_deg)  # no placement: a robot alone lies at the origin


def _check_geometry(a: Assembly) -> None:
    for ids in robots(a):
        _check_robot_geometry(robot_of(a, ids) if len(ids) < len(a.modules) else a)


def _check_robot_geometry(a: Assembly) -> None:
    config = a.configuration()
    joints = a.joint_angles()
    poses, loop_errors = geometry.module_poses(config, joints)
    for e, dpos, dang in loop_errors:
        if dpos > LOOP_POSITION_TOLERANCE or math.degrees(dang) > LOOP_ANGLE_TOLERANCE_DEG:
            raise AssemblyError(
                f"the loop closed by the dock of module {e.u} port {e.port_u} to module {e.v} "
                f"port {e.port_v} does not close: faces {dpos * 1000:.1f} mm and "
                f"{math.degrees(dang):.1f} deg apart (tolerance {LOOP_POSITION_TOLERANCE * 1000:g}"
                f" mm, {LOOP_ANGLE_TOLERANCE_DEG:g} deg); set 'joints' so it closes"
            )
    pair = geometry.find_overlap(config, joints, poses)
    if pair is not None:
        raise AssemblyError(f"modules {pair[0]} and {pair[1]} overlap in space")
