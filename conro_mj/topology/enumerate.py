"""Every non-isomorphic Conro tree of 1..N modules (cf. Chen & Burdick, the paper's ref. [10]).

Level n+1 is built from level n by docking a new module's port 1 into every free passive port
(2, 3, 4) of every module of every configuration, in both orientations when `orientations`,
and keeping one configuration per canonical key. Nothing is counted by formula; the tests
compare the counts with the Fuss-Catalan numbers C(3n, n) / (2n + 1) that they must equal.

Straight-buildable: with all joints straight (and belly-up docks honoured), no two modules'
boxes overlap, as `conro_mj.robot.geometry.find_overlap` decides. A configuration one of whose
one-module-smaller sub-configurations already overlaps overlaps too, so the check is skipped
for those. Also here: small generators (random trees, rings, relabelling) for tests and benches,
and `from_configuration`, which makes an enumerated tree a buildable assembly.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from conro_mj.errors import InputError
from conro_mj.robot.assembly import Assembly, Dock, Host, ModuleSpec, validate
from conro_mj.robot.configuration import BELLY_DOWN, BELLY_UP, Configuration, Connection
from conro_mj.robot.shapes import HostSpec
from conro_mj.topology.canonical import canonical_form, canonical_key
from conro_mj.topology.graphs import ACTIVE_PORT, DEFAULT_TYPE, PASSIVE_PORTS

__all__ = [
    "LIMIT_S", "MEASURED_S", "Enumeration", "OverlapFn", "Progress", "buildable_configurations",
    "check_size", "count_configurations", "enumerate_configurations", "estimate_seconds",
    "extensions", "from_configuration", "overlap_flags", "random_tree", "relabelled", "ring",
    "straight_buildable",
]

Progress = Callable[[str, int, int], None]  # (stage, done, total)
OverlapFn = Callable[[Configuration], "tuple[int, int] | None"]


@dataclass
class Enumeration:
    """Non-isomorphic configurations per size, and for each the indices of its parents."""

    max_modules: int
    orientations: bool
    configurations: dict[int, list[Configuration]] = field(default_factory=dict)
    parents: dict[int, list[list[int]]] = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def counts(self) -> dict[int, int]:
        """Number of non-isomorphic configurations of each size."""
        return {n: len(c) for n, c in self.configurations.items()}


def _reporter(progress: bool | Progress | None) -> Progress | None:
    """A (stage, done, total) callback: from None/False (none), True (a tqdm bar, drawn only
    when stderr is a terminal) or a callable."""
    from conro_mj import progress as pg

    if not progress:
        return None
    if callable(progress):
        return progress
    if not pg.on_terminal():
        return None
    bars: dict = {}

    def bar(stage: str, done: int, total: int) -> None:
        if stage not in bars:
            bars[stage] = pg.bar(total, stage, leave=True)
        b = bars[stage]
        b.update(done - b.n)
        if done >= total:
            b.close()
    return bar


def _free_passive_ports(config: Configuration) -> list[tuple[int, int]]:
    """(module, port) of each free passive port, in module then port order."""
    used = {(c.a, c.port_a) for c in config.connections}
    used |= {(c.b, c.port_b) for c in config.connections}
    return [(m, p) for m in config.modules for p in PASSIVE_PORTS if (m, p) not in used]


def extensions(
    config: Configuration, orientations: bool = False, module_type: str = DEFAULT_TYPE
) -> list[Configuration]:
    """Every configuration made by docking one new module's port 1 into a free passive port."""
    new = max(config.modules, default=-1) + 1
    kinds = (BELLY_DOWN, BELLY_UP) if orientations else (BELLY_DOWN,)
    modules = {**config.modules, new: module_type}
    out = []
    for m, p in _free_passive_ports(config):
        for o in kinds:
            conn = config.connections + (Connection(new, ACTIVE_PORT, m, p, o),)
            out.append(Configuration(modules, conn, config.order + (new,)))
    return out


def enumerate_configurations(
    max_modules: int,
    orientations: bool = False,
    progress: bool | Progress | None = None,
    module_type: str = DEFAULT_TYPE,
) -> Enumeration:
    """All non-isomorphic Conro trees of 1..max_modules modules, deduplicated by canonical key.

    `orientations` counts belly-up and belly-down docks as different. `progress`: True for a
    tqdm bar on stderr, or a callable (stage, done, total).
    """
    if max_modules < 1:
        raise ValueError(f"max_modules must be at least 1, got {max_modules}")
    report = _reporter(progress)
    start = time.perf_counter()
    result = Enumeration(max_modules, orientations)
    result.configurations[1] = [Configuration({0: module_type}, (), (0,))]
    result.parents[1] = [[]]
    for n in range(2, max_modules + 1):
        index: dict[str, int] = {}
        level: list[Configuration] = []
        parents: list[list[int]] = []
        previous = result.configurations[n - 1]
        for i, config in enumerate(previous):
            for child in extensions(config, orientations, module_type):
                key = canonical_key(child, orientations)
                j = index.get(key)
                if j is None:
                    index[key] = len(level)
                    level.append(child)
                    parents.append([i])
                elif parents[j][-1] != i:
                    parents[j].append(i)
            if report:
                report(f"enumerate {n} modules", i + 1, len(previous))
        result.configurations[n] = level
        result.parents[n] = parents
    result.seconds = time.perf_counter() - start
    return result


class _StraightGeometry:
    """Poses and collision boxes, all joints straight, of the non-overlapping configurations of
    the previous level, so that a child costs one pose and the new module's pairs only.

    The test is `geometry.find_overlap`'s, built from its parts (module_poses' child_pose,
    module_boxes, box_penetration, OVERLAP_TOLERANCE, the 1.2-length reach); calling
    find_overlap on every configuration of N = 7 took about 13 ms each, 113 s in all.
    """

    def __init__(self):
        from conro_mj.robot import geometry
        from conro_mj.robot.module import LENGTH

        self.g = geometry
        self.reach = LENGTH * 1.2
        self.previous: dict[int, dict[int, tuple]] = {}
        self.current: dict[int, dict[int, tuple]] = {}

    def next_level(self) -> None:
        self.previous, self.current = self.current, {}

    def overlaps(self, config: Configuration, index: int, parent: int | None) -> bool:
        """Whether `config` (extending `parent` of the previous level by its newest module)
        overlaps; remembers its geometry when it does not."""
        g = self.g
        if parent is None:  # a single module
            pose = np.eye(4)
            self.current[index] = {m: (pose, list(g.module_boxes(pose).values()))
                                   for m in config.modules}
            return False
        last = config.connections[-1]
        new, (m, port, o) = last.a, (last.b, last.port_b, last.orientation)
        known = self.previous[parent]
        pose = g.child_pose(known[m][0], g.Edge(m, port, new, last.port_a, o), {})
        boxes = list(g.module_boxes(pose).values())
        centres = np.array([p[:3, 3] for p, _ in known.values()])
        near = np.linalg.norm(centres - pose[:3, 3], axis=1) < self.reach
        others = [a for (_, bs), close in zip(known.values(), near, strict=True) if close
                  for a in bs]
        # only pairs whose circumscribed spheres meet can overlap
        for i, j in zip(*np.nonzero(_spheres_meet(others, boxes)), strict=True):
            if g.box_penetration(others[i], boxes[j]) > g.OVERLAP_TOLERANCE:
                return True
        self.current[index] = {**known, new: (pose, boxes)}
        return False


def _spheres_meet(a: list, b: list) -> np.ndarray:
    """len(a) x len(b): whether the boxes' circumscribed spheres meet (else the boxes are
    apart too)."""
    if not a or not b:
        return np.zeros((len(a), len(b)), bool)
    ca, cb = np.array([x.center for x in a]), np.array([x.center for x in b])
    ra = np.linalg.norm(np.array([x.half for x in a]), axis=1)
    rb = np.linalg.norm(np.array([x.half for x in b]), axis=1)
    gap = np.linalg.norm(ca[:, None, :] - cb[None, :, :], axis=2)
    return gap <= ra[:, None] + rb[None, :]


def straight_buildable(
    enumeration: Enumeration,
    overlap: OverlapFn | None = None,
    progress: bool | Progress | None = None,
) -> dict[int, int]:
    """How many configurations of each size have no overlapping modules with joints straight.

    A configuration with an overlapping parent overlaps without being checked. `overlap(config)`
    returns an overlapping pair or None (e.g. geometry.find_overlap) and is called on the others;
    by default only the newest module's pairs are tested, with geometry's own functions.
    """
    return {n: flags.count(False)
            for n, flags in overlap_flags(enumeration, overlap, progress).items()}


def buildable_configurations(enumeration: Enumeration, n: int) -> list[Configuration]:
    """The configurations of n modules that build with straight joints, in enumeration order."""
    flags = overlap_flags(enumeration)[n]
    return [c for c, bad in zip(enumeration.configurations[n], flags, strict=True) if not bad]


def overlap_flags(
    enumeration: Enumeration,
    overlap: OverlapFn | None = None,
    progress: bool | Progress | None = None,
) -> dict[int, list[bool]]:
    """Per size, per configuration (in enumeration order): whether straight joints make two
    of its modules overlap (see straight_buildable)."""
    report = _reporter(progress)
    geometry = _StraightGeometry() if overlap is None else None
    overlapping: dict[int, list[bool]] = {}
    for n, level in enumeration.configurations.items():
        flags = []
        if geometry is not None:
            geometry.next_level()
        for i, config in enumerate(level):
            parents = enumeration.parents[n][i]
            if any(overlapping[n - 1][j] for j in parents):
                flags.append(True)
            elif overlap is not None:
                flags.append(overlap(config) is not None)
            else:
                flags.append(geometry.overlaps(config, i, parents[0] if parents else None))
            if report:
                report(f"straight-buildable {n} modules", i + 1, len(level))
        overlapping[n] = flags
    return overlapping


def count_configurations(
    max_modules: int,
    orientations: bool = False,
    progress: bool | Progress | None = None,
    buildable: bool = True,
    overlap: OverlapFn | None = None,
) -> dict:
    """Plain data for `conro-mj enumerate --json`:
    {"counts": {"1": c1, ...}, "straight_buildable": {"1": b1, ...} or None}."""
    result = enumerate_configurations(max_modules, orientations, progress)
    counts = {str(n): c for n, c in result.counts.items()}
    built = None
    if buildable:
        built = {str(n): b for n, b in straight_buildable(result, overlap, progress).items()}
    return {"counts": counts, "straight_buildable": built}


# --- how long an enumeration takes ---------------------------------------------------------

# Seconds to enumerate every tree of 1..n modules and geometry-check it (what `conro-mj
# enumerate` and the atlas do first), measured with scripts/bench_enumerate.py on the
# 2-core test machine (2026-12-18, mujoco 4.1.0, Python 3.11): n -> seconds.
MEASURED_S = {4: 0.03, 5: 0.18, 6: 0.83, 7: 4.44}
# with --orientations (belly-up and belly-down told apart: 440, 4368, 45696 and 496128
# trees), measured while the other core ran the test suite, so on the slow side
MEASURED_ORIENTATIONS_S = {4: 0.25, 5: 9.1, 6: 95.4, 7: 380.0}
# The fit (least squares of log seconds over n): t(n) = 4.5 s x 5.2^(n - 7), one module
# more costing about 5.2 times as long, as the trees grow (7752 at 7, 43263 at 8). It
# predicts 23 s at 8 and 122 s at 9 modules (docs/synthesis.md: measured 22 s and 121 s), 10.6 min
# at 10: sizes from 10 modules are refused without --force. With orientations the same
# fit gives 11x per module: 7 modules estimated 11 min (measured 6.3 min, under load) and
# 8 about 2 h, so from 7 modules on --orientations needs --force.
LIMIT_S = 600.0  # about 10 minutes


def _fit(measured: dict[int, float]) -> tuple[float, float]:
    """(slope, intercept) of log seconds against modules, least squares."""
    ns = np.array(sorted(measured), dtype=float)
    return tuple(float(c) for c in np.polyfit(ns, np.log([measured[int(n)] for n in ns]), 1))


def estimate_seconds(n: int, orientations: bool = False) -> float:
    """Roughly how long enumerating (and geometry-checking) every tree of up to n modules
    takes here, from the measured growth (MEASURED_S); for refusing sizes that would run
    for hours."""
    slope, intercept = _fit(MEASURED_ORIENTATIONS_S if orientations else MEASURED_S)
    return math.exp(intercept + slope * n)


def check_size(n: int, what: str, orientations: bool = False, force: bool = False) -> None:
    """InputError when enumerating n modules would take more than LIMIT_S (saying the
    estimate), unless `force`."""
    estimate = estimate_seconds(n, orientations)
    if estimate > LIMIT_S and not force:
        raise InputError(f"{what} {n}: enumerating every tree would take about "
                         f"{_duration(estimate)} here (more than {LIMIT_S / 60:g} min); "
                         "add --force to run it anyway")


def _duration(seconds: float) -> str:
    """A long time in the unit that reads best: minutes, hours, days or years."""
    for unit, size in (("years", 365 * 86400), ("days", 86400), ("h", 3600)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds / 60:.0f} min"


# --- generators for tests and benches -------------------------------------------------------


def random_tree(
    n: int, rng: random.Random | int | None = None, orientations: bool = False,
    types: tuple[str, ...] = (DEFAULT_TYPE,),
) -> Configuration:
    """A random Conro tree of n modules (IDs 0..n-1): each new module docks its port 1 into a
    uniformly chosen free passive port."""
    rng = rng if isinstance(rng, random.Random) else random.Random(rng)
    modules = {0: rng.choice(types)}
    free = [(0, p) for p in PASSIVE_PORTS]
    connections = []
    for new in range(1, n):
        m, p = free.pop(rng.randrange(len(free)))
        o = rng.choice((BELLY_DOWN, BELLY_UP)) if orientations else BELLY_DOWN
        modules[new] = rng.choice(types)
        connections.append(Connection(new, ACTIVE_PORT, m, p, o))
        free += [(new, q) for q in PASSIVE_PORTS]
    return Configuration(modules, tuple(connections))


def ring(n: int, module_type: str = DEFAULT_TYPE) -> Configuration:
    """A loop of n modules: module i's port 1 into module i+1's port 3, the last into the first."""
    if n < 2:
        raise ValueError(f"a ring needs at least 2 modules, got {n}")
    return Configuration({i: module_type for i in range(n)},
                         tuple(Connection(i, ACTIVE_PORT, (i + 1) % n, 3) for i in range(n)))


def relabelled(
    config: Configuration, rng: random.Random | int | None = None, id_offset: int = 100
) -> Configuration:
    """The same configuration with shuffled module IDs, order, connection order and sides
    (the anchor, if any, renamed with its module)."""
    rng = rng if isinstance(rng, random.Random) else random.Random(rng)
    old = list(config.modules)
    new = rng.sample(range(id_offset, id_offset + 10 * len(old) + 1), len(old))
    ren = dict(zip(old, new, strict=True))
    modules = {ren[m]: config.modules[m] for m in rng.sample(old, len(old))}
    conns = []
    for c in config.connections:
        if rng.random() < 0.5:
            conns.append(Connection(ren[c.a], c.port_a, ren[c.b], c.port_b, c.orientation))
        else:
            conns.append(Connection(ren[c.b], c.port_b, ren[c.a], c.port_a, c.orientation))
    rng.shuffle(conns)
    order = list(modules)
    rng.shuffle(order)
    anchor = None if config.anchor is None else (ren[config.anchor[0]], config.anchor[1])
    return Configuration(modules, tuple(conns), tuple(order), anchor)


def from_configuration(config: Configuration, host: HostSpec | str = "free") -> Assembly:
    """A tree configuration (e.g. one this module enumerates) as a buildable assembly.

    Every connection must be a dock (a port 1 into a passive port). `host` "free" plugs the
    host cable into the first free port in the configuration's canonical order (structure
    alone decides it), None leaves it out, or (module id, port). Module IDs are kept, except
    that a configuration using ID 0 (the host's) has every ID shifted up by one.

    It lives here, not beside the builders in `conro_mj.robot.shapes` (where it was until
    issue 14's leftovers): picking the host's port needs `canonical_form`, and the robot
    group must not import topology. Its inputs are what this module produces.

    Raises:
        ValueError: a connection is not a dock.
        AssemblyError: the assembly cannot be built (e.g. two modules overlap).
    """
    if 0 in config.modules:
        config = Configuration(
            {m + 1: t for m, t in config.modules.items()},
            tuple(Connection(c.a + 1, c.port_a, c.b + 1, c.port_b, c.orientation)
                  for c in config.connections))
    docks = []
    for c in config.connections:
        if c.port_a == ACTIVE_PORT and c.port_b != ACTIVE_PORT:
            docks.append(Dock(c.a, c.b, c.port_b, c.orientation))
        elif c.port_b == ACTIVE_PORT and c.port_a != ACTIVE_PORT:
            docks.append(Dock(c.b, c.a, c.port_a, c.orientation))
        else:
            raise ValueError(f"connection {c} is not a dock (port 1 into a passive port)")
    if host == "free":
        used = {(d.active, ACTIVE_PORT) for d in docks} | {(d.passive, d.port) for d in docks}
        order = canonical_form(config).order
        host = next(((m, p) for m in order for p in (3, 2, 4, 1) if (m, p) not in used), None)
    assembly = Assembly(
        modules=tuple(ModuleSpec(i) for i in config.modules),
        docks=tuple(docks),
        host=None if host is None else Host(*host),
        joints={},
    )
    validate(assembly)
    return assembly
