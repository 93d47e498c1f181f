"""The catalog of known configurations: one JSON file per robot in `catalog/`.

A file holds the robot's reference assembly, a role name per module and a role-based gait
(see docs/catalog.md, "Adding a robot"). Loading validates everything and indexes the
entries by canonical key, so identification is one lookup.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from conro_mj.control.gait import Gait, JointWave
from conro_mj.errors import InputError, check_number, check_object, read_json, show
from conro_mj.robot import assembly as asm
from conro_mj.robot import geometry
from conro_mj.robot import module as mod
from conro_mj.topology.identification import Catalog, CatalogEntry

__all__ = [
    "CATALOG_DIR", "CatalogError", "RobotSpec", "find", "gait_to_json", "load_catalog",
    "parse_gait", "reference_entry", "robot_assembly",
]

CATALOG_DIR = Path(__file__).resolve().parents[2] / "catalog"
WAVE_KEYS = {"amplitude_deg", "offset_deg", "phase"}


class CatalogError(InputError):
    """A catalog file that cannot be used; the message names the file and the entry."""


@dataclass(frozen=True)
class RobotSpec:
    """What a catalog entry carries besides its configuration: plan, roles, gait."""

    name: str
    description: str
    assembly: asm.Assembly
    roles: dict[int, str]
    gait: Gait
    path: Path


def _wave(data, where: str) -> JointWave:
    if not isinstance(data, dict) or not set(data) <= WAVE_KEYS:
        raise CatalogError(f"{where} must be an object with keys from {sorted(WAVE_KEYS)}")
    for k, v in data.items():
        _number(v, f"{where}.{k}")
    return JointWave(math.radians(data.get("amplitude_deg", 0.0)),
                     math.radians(data.get("offset_deg", 0.0)), float(data.get("phase", 0.0)))


def parse_gait(data, role_names: set[str], where: str) -> Gait:
    """A Gait from its JSON form; every role must be a role of the entry."""
    check_object(data, where, {"period_s", "heading", "roles"}, {"ramp_s", "rolls"},
                 CatalogError)
    period = _number(data["period_s"], f"{where}.period_s", positive=True)
    heading = data["heading"]
    if not isinstance(heading, dict) or heading.get("role") not in role_names:
        raise CatalogError(f"{where}.heading.role must name one of the entry's roles")
    heading_deg = _number(heading.get("deg", 0.0), f"{where}.heading.deg")
    ramp = _number(data.get("ramp_s", 1.0), f"{where}.ramp_s")
    if ramp < 0:
        raise CatalogError(f"{where}.ramp_s must not be negative, got {ramp}")
    rolls = data.get("rolls", False)
    if not isinstance(rolls, bool):
        raise CatalogError(f"{where}.rolls must be true or false, got {show(rolls)}")
    if not isinstance(data["roles"], dict):
        raise CatalogError(f"{where}.roles must map role names to joint waves")
    roles = {}
    for role, joints in data["roles"].items():
        if role not in role_names:
            raise CatalogError(f"{where}.roles: {role!r} is not a role of this entry")
        if not isinstance(joints, dict) or not set(joints) <= set(mod.JOINTS):
            raise CatalogError(f"{where}.roles.{role} must map joints {mod.JOINTS} to waves")
        roles[role] = {j: _wave(w, f"{where}.roles.{role}.{j}") for j, w in joints.items()}
        for j, w in roles[role].items():
            lo, hi = mod.joint_range(j)
            if not lo - 1e-9 <= w.offset - abs(w.amplitude) <= w.offset + abs(w.amplitude) <= (
                    hi + 1e-9):
                raise CatalogError(f"{where}.roles.{role}.{j}: offset + amplitude exceeds the "
                                   f"joint range {mod.JOINT_RANGE_DEG[j]} deg")
    return Gait(period, roles, heading["role"], heading_deg, ramp, rolls)


def gait_to_json(gait: Gait, digits: int = 3) -> dict:
    """The JSON form of a gait (the inverse of parse_gait): degrees rounded to `digits`,
    each amplitude shrunk where rounding would carry offset + amplitude past the range."""
    roles = {}
    for role, waves in gait.roles.items():
        roles[role] = {}
        for j, w in waves.items():
            hi = mod.JOINT_RANGE_DEG[j][1]
            off = round(math.degrees(w.offset), digits)
            off = min(max(off, -hi), hi)
            room = hi - abs(off)
            amp = round(math.degrees(w.amplitude), digits)
            amp = math.copysign(min(abs(amp), math.floor(room * 10**digits) / 10**digits), amp)
            roles[role][j] = {"amplitude_deg": amp, "offset_deg": off,
                              "phase": round(w.phase % 1.0, 4)}
    out = {"period_s": round(gait.period, 4),
           "heading": {"role": gait.heading_role, "deg": round(gait.heading_deg, digits)},
           "ramp_s": gait.ramp_s, "roles": roles}
    if gait.rolls:
        out["rolls"] = True
    return out


def _number(value, where: str, positive: bool = False) -> float:
    """A finite number (positive if asked), or CatalogError naming `where`."""
    return check_number(value, where, CatalogError, low=0 if positive else None, strict=True)


def load_robot(path: str | Path) -> RobotSpec:
    """Read and validate one catalog file."""
    path = Path(path)
    data = read_json(path, CatalogError, path.name)
    if not isinstance(data, dict):
        raise CatalogError(f"{path.name}: must hold a JSON object")
    for key in ("name", "assembly", "roles", "gait"):
        if key not in data:
            raise CatalogError(f"{path.name}: missing key {key!r}")
    try:
        assembly = asm.from_dict(data["assembly"])
    except asm.AssemblyError as e:
        raise CatalogError(f"{path.name}: assembly: {e}") from None
    if not isinstance(data["roles"], dict):
        raise CatalogError(f"{path.name}: roles must map module ids to role names")
    roles = {}
    for k, role in data["roles"].items():
        if not k.isdigit() or int(k) not in assembly.ids:
            raise CatalogError(f"{path.name}: roles: {k!r} is not a module of the assembly")
        roles[int(k)] = str(role)
    missing = set(assembly.ids) - set(roles)
    if missing:
        raise CatalogError(f"{path.name}: roles: module {min(missing)} has no role")
    if len(set(roles.values())) != len(roles):
        raise CatalogError(f"{path.name}: roles: role names must be unique")
    gait = parse_gait(data["gait"], set(roles.values()), f"{path.name}: gait")
    return RobotSpec(str(data["name"]), str(data.get("description", "")), assembly, roles,
                     gait, path)


def reference_entry(spec: RobotSpec) -> CatalogEntry:
    """The entry identification indexes: configuration (anchored at the plan's host), roles,
    the spec as data, and the reference pose as tilt readings (`geometry.planned_down`)."""
    a = spec.assembly
    config = a.configuration()
    down = geometry.planned_down(config, a.joint_angles(), a.euler_deg)
    return CatalogEntry(spec.name, config, spec.roles, spec, down)


def load_catalog(directory: str | Path = CATALOG_DIR) -> Catalog:
    """All `*.json` robots of a directory, indexed by canonical key (sorted by file name).

    Args:
        directory: the catalog folder; default the repository's `catalog/`.

    Returns:
        A Catalog of CatalogEntry (name, configuration, roles, gait), one per file.

    Raises:
        CatalogError: no files, a bad file, two entries of the same shape or name.
    """
    directory = Path(directory)
    files = sorted(directory.glob("*.json"))
    if not files:
        raise CatalogError(f"no catalog files (*.json) in {directory}")
    catalog = Catalog()
    names = set()
    for f in files:
        spec = load_robot(f)
        if spec.name in names:
            raise CatalogError(f"{f.name}: the name {spec.name!r} is used by another entry")
        names.add(spec.name)
        try:
            catalog.add(reference_entry(spec))
        except ValueError as e:
            raise CatalogError(f"{f.name}: {e}") from None
    return catalog


def robot_assembly(name: str, catalog: Catalog, what: str = "robot") -> asm.Assembly:
    """The assembly a command's robot argument names: a catalog entry, a builder
    (shapes.BUILDERS) or an assembly file, in that order; InputError naming `what` else."""
    from conro_mj.robot import shapes

    if any(e.name == name for e in catalog):
        return find(catalog, name).assembly
    if name in shapes.BUILDERS:
        return shapes.BUILDERS[name]()
    if Path(name).suffix.lower() == ".json" or Path(name).exists():
        return asm.load_assembly(name)
    known = ", ".join(sorted({e.name for e in catalog} | set(shapes.BUILDERS)))
    raise InputError(f"{what} {name!r} is neither a catalog entry, a builder ({known}) "
                     "nor an assembly file")


def find(catalog: Catalog, name: str) -> RobotSpec:
    """The entry called `name`; CatalogError listing the names if there is none."""
    for entry in catalog:
        if entry.name == name:
            return entry.data
    names = ", ".join(sorted(e.name for e in catalog))
    raise CatalogError(f"no catalog entry named {name!r} (known: {names})")
