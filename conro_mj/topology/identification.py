"""Configuration identification (the paper, Sec. 5 and 6): catalog, lookup, mapping.

`identify` keys a configuration (`canonical.canonical_key`: equal exactly when isomorphic, see
canonical.py) and looks the key up in a `Catalog` (a dict key -> `CatalogEntry`, so O(1) in the
catalog's size). It maps physical modules to the entry's roles through the canonical positions
(for a symmetric robot, the automorphism is chosen from the configuration's `anchor`, the host
cable's module and port, or from tilt readings when the robot rests otherwise than its catalog
pose; never from IDs: see `canonical._anchored_order` and `_by_pose`), and for unknown
configurations lists the nearest entries (see `similarity`). `feature_vector` (features.py) is
the Sec. 6 heuristic, a pre-filter only.

The canonical form and the feature vector live in their own modules and are re-exported here,
so `from conro_mj.topology.identification import canonical_key` keeps working.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from conro_mj.errors import InputError
from conro_mj.robot.configuration import Configuration
from conro_mj.topology.canonical import (
    KEY_VERSION,
    CanonicalForm,
    automorphic_orders,
    canonical_form,
    canonical_key,
)
from conro_mj.topology.features import FeatureVector, characteristic_polynomial, feature_vector
from conro_mj.topology.graphs import PORTS, configuration_from_matrix, port_table

__all__ = [
    "KEY_VERSION", "CanonicalForm", "Catalog", "CatalogEntry", "FeatureVector", "Identification",
    "as_configuration", "automorphic_orders", "canonical_form", "canonical_key",
    "characteristic_polynomial", "feature_vector", "identify", "module_correspondence",
    "similarity",
]


# --- catalog ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class CatalogEntry:
    """A known configuration: its name, reference configuration, roles and free-form data.

    `roles` maps reference module IDs to role names (a module without one is named by its ID);
    `data` is whatever the catalog loader attaches (gait, description, ...). `down` is the
    pose the gait assumes, as tilt readings: gravity's unit direction in each reference
    module's frame (None: no reference pose, the mapping never looks at one).
    """

    name: str
    configuration: Configuration
    roles: dict[int, str] = field(default_factory=dict)
    data: Any = None
    down: dict[int, tuple[float, float, float]] | None = None


class Catalog:
    """Catalog entries indexed by canonical key: lookup is one dict access.

    All keys are computed in one view (`orientations`); a physical configuration is keyed in the
    same view before lookup. Adding a second entry with the key of an existing one is an error.
    Entries go in through `add` only; `by_key` is a read-only view of the index.
    """

    def __init__(self, entries: Iterable[CatalogEntry] = (), orientations: bool = False):
        self.orientations = orientations
        self._by_key: dict[str, CatalogEntry] = {}
        self._forms: dict[str, CanonicalForm] = {}
        for entry in entries:
            self.add(entry)

    @property
    def by_key(self) -> Mapping[str, CatalogEntry]:
        """The index, canonical key -> entry (read-only: add entries with `add`)."""
        return MappingProxyType(self._by_key)

    def add(self, entry: CatalogEntry) -> str:
        """Index an entry; returns its key. Raises InputError on bad roles or a duplicate."""
        unknown = set(entry.roles) - set(entry.configuration.modules)
        if unknown:
            raise InputError(f"catalog entry {entry.name!r}: roles name modules "
                             f"{sorted(unknown)} that are not in its configuration")
        form = canonical_form(entry.configuration, self.orientations)
        other = self._by_key.get(form.key)
        if other is not None:
            raise InputError(f"catalog entries {other.name!r} and {entry.name!r} are the same "
                             f"configuration (key {form.key[:60]}...)")
        self._by_key[form.key] = entry
        self._forms[form.key] = form
        return form.key

    def lookup(self, key: str) -> CatalogEntry | None:
        """The entry with this canonical key, or None."""
        return self._by_key.get(key)

    def form(self, key: str) -> CanonicalForm:
        """The canonical form of the entry with this key (for the module mapping)."""
        return self._forms[key]

    def __len__(self) -> int:
        return len(self._by_key)

    def __iter__(self):
        return iter(self._by_key.values())

    def __contains__(self, key: object) -> bool:
        return key in self._by_key


# --- identification --------------------------------------------------------------------------


@dataclass(frozen=True)
class Identification:
    """What `identify` found (frozen: a result, built once by `identify`).

    Attributes (also the constructor's arguments, in this order):
        match: the catalog entry's name; None when unknown (or no catalog was given).
        mapping: physical module ID -> its role in that entry ({} when unknown).
        key: the configuration's canonical key (`canonical.canonical_key`), in the catalog's
            view.
        automorphisms: the configuration's symmetry count, >= 1 (the mapping is one choice
            among that many, made from the anchor or the pose).
        nearest: (name, score) of the closest entries when unknown, best first, score in
            [0, 1] by `similarity`; [] on a match.
        entry: the matched `CatalogEntry` (None when unknown); not in the repr.
        anchored: whether the physical anchor (host module and port) was mapped onto the
            reference's own anchor: None when one of the two has no anchor, False when the
            anchor's orbit cannot reach it and the fallback rule decided (see
            `canonical.canonical_form`).
        chosen_by: what picked the automorphism: "structure" (there is only one), "anchor"
            or "pose" (the tilt readings).
    """

    match: str | None
    mapping: dict[int, str]
    key: str
    automorphisms: int
    nearest: list[tuple[str, float]] = field(default_factory=list)
    entry: CatalogEntry | None = field(default=None, repr=False)
    anchored: bool | None = None
    chosen_by: str = "structure"

    def as_dict(self) -> dict:
        """The old name of `to_json`."""
        return self.to_json()

    def to_json(self) -> dict:
        """Plain JSON-ready data (module IDs as string keys)."""
        return {
            "match": self.match,
            "mapping": {str(m): r for m, r in self.mapping.items()},
            "key": self.key,
            "automorphisms": self.automorphisms,
            "nearest": [[name, score] for name, score in self.nearest],
            "anchored": self.anchored,
            "chosen_by": self.chosen_by,
        }


def as_configuration(obj: Any) -> Configuration:
    """A Configuration from a Configuration, a configuration matrix, or a discovery result.

    Args:
        obj: a `Configuration` (returned as is); a configuration matrix C2, a (4N, 4N) array
            of 0/1 (`graphs.configuration_from_matrix`, modules 0..N-1); or anything with a
            `.configuration()` method returning a Configuration (e.g. a `DiscoveryResult`).

    Returns:
        The Configuration.

    Raises:
        TypeError: `obj` is none of these, or its `.configuration()` returns something else.
        ValueError: the matrix is not a configuration matrix (shape, entries).
    """
    if isinstance(obj, Configuration):
        return obj
    if isinstance(obj, np.ndarray):
        return configuration_from_matrix(obj)
    method = getattr(obj, "configuration", None)
    if callable(method):
        config = method()
        if not isinstance(config, Configuration):
            raise TypeError(f"{type(obj).__name__}.configuration() returned "
                            f"{type(config).__name__}, not a Configuration")
        return config
    raise TypeError(f"cannot identify a {type(obj).__name__}: expected a Configuration, a "
                    "configuration matrix or an object with a .configuration() method")


def _as_catalog(catalog: Any, orientations: bool | None) -> Catalog | None:
    if catalog is None or isinstance(catalog, Catalog):
        return catalog
    if isinstance(catalog, Mapping):
        cat = Catalog(orientations=bool(orientations))
        for entry in catalog.values():
            cat.add(entry)
        return cat
    return Catalog(catalog, orientations=bool(orientations))


def identify(
    config: Any,
    catalog: Catalog | Mapping[str, CatalogEntry] | Iterable[CatalogEntry] | None = None,
    *,
    orientations: bool | None = None,
    nearest: int = 3,
    down: Mapping[int, Any] | None = None,
) -> Identification:
    """Identify a configuration against a catalog.

    On a match, the mapping sends physical module `order[i]` of the canonical form to the
    reference module at the same canonical position, then through the entry's roles. Both
    orders put their anchor as early as its orbit allows, so a physical anchor in the orbit of
    the reference's anchor is mapped onto it.

    Args:
        config: what `as_configuration` takes: a Configuration, a (4N, 4N) configuration
            matrix, or an object with `.configuration()` (a `DiscoveryResult`).
        catalog: a Catalog (its view is used), or a dict/iterable of CatalogEntry (re-indexed
            in the view `orientations`); None: only the key is computed.
        orientations: the view when the catalog is not a Catalog (default False).
        nearest: when unknown, how many entries to list by `similarity` (best first, ties by
            name).
        down: tilt readings, module -> gravity's direction in its frame (3 floats), as the
            robot senses them: lets a symmetric robot resting otherwise than the catalog pose
            take the automorphism that matches the entry's reference pose
            (`CatalogEntry.down`) instead of the anchored one.

    Returns:
        An `Identification`: the match (or None and the nearest entries), the mapping to roles,
        the key, the automorphism count and what chose among them.

    Raises:
        TypeError: `config` is not one of the accepted kinds (`as_configuration`).
        ValueError: `config` is a matrix that is not a configuration matrix.
        InputError: re-indexing a dict/iterable catalog found bad roles or two entries with
            one key (`Catalog.add`).
    """
    config = as_configuration(config)
    cat = _as_catalog(catalog, orientations)
    view = cat.orientations if cat is not None else bool(orientations)
    form = canonical_form(config, view)
    if cat is None:
        return Identification(None, {}, form.key, form.automorphisms)
    entry = cat.lookup(form.key)
    if entry is None:
        scores = [(e.name, similarity(config, e.configuration, view)) for e in cat]
        scores.sort(key=lambda s: (-s[1], s[0]))
        return Identification(None, {}, form.key, form.automorphisms, scores[:nearest])
    ref = cat.form(form.key)
    orders = [form.order]
    if down and entry.down and form.automorphisms > 1:
        orders = automorphic_orders(config, view)
    order, chosen_by = _by_pose(orders, ref.order, down, entry.down)
    if form.automorphisms == 1:
        chosen_by = "structure"
    corr = dict(zip(order, ref.order, strict=True))
    mapping = {phys: entry.roles.get(refm, str(refm)) for phys, refm in corr.items()}
    return Identification(entry.name, mapping, form.key, form.automorphisms, [], entry,
                          _anchored(config.anchor, entry.configuration.anchor, corr), chosen_by)


POSE_TIE = 1e-3  # pose mismatches this close to the best are a tie: the anchor decides


def _by_pose(orders: list[tuple[int, ...]], ref_order: tuple[int, ...],
             down: Mapping[int, Any] | None, ref_down: Mapping[int, Any] | None
             ) -> tuple[tuple[int, ...], str]:
    """The automorphic order whose reference pose best matches the sensed tilt readings, and
    what decided ("pose", or "anchor" when there is one order or a tie within POSE_TIE).

    Mismatch: the sum over modules of the squared difference between the gravity direction
    a module senses and the one its reference module has in the catalog pose. `orders` come
    sorted by the anchor's position, so among ties the anchored order wins."""
    if len(orders) == 1:
        return orders[0], "anchor"

    def mismatch(order):
        return sum(float(np.sum((np.asarray(down[m]) - np.asarray(ref_down[r])) ** 2))
                   for m, r in zip(order, ref_order, strict=True) if m in down and r in ref_down)

    scores = [mismatch(o) for o in orders]
    best = min(scores)
    pick = next(i for i, sc in enumerate(scores) if sc <= best + POSE_TIE)
    return orders[pick], "anchor" if pick == 0 else "pose"


def _anchored(physical: tuple[int, int] | None, reference: tuple[int, int] | None,
              corr: dict[int, int]) -> bool | None:
    """Whether the correspondence takes the physical anchor onto the reference's anchor."""
    if physical is None or reference is None or physical[0] not in corr:
        return None
    return corr[physical[0]] == reference[0] and physical[1] == reference[1]


def module_correspondence(a: Configuration, b: Configuration,
                          orientations: bool = False) -> dict[int, int] | None:
    """An isomorphism a -> b (module ID to module ID) chosen as `identify` does, or None."""
    fa, fb = canonical_form(a, orientations), canonical_form(b, orientations)
    if fa.key != fb.key:
        return None
    return dict(zip(fa.order, fb.order, strict=True))


# --- nearest entries ---------------------------------------------------------------------------


def similarity(a: Configuration, b: Configuration, orientations: bool = False) -> float:
    """How alike two configurations are, in [0, 1]; 1.0 exactly when they are isomorphic.

    The measure: grow a port-preserving correspondence from every pair of same-type seed modules
    (breadth-first, port order; a step follows port p on both sides to modules of the same type
    entered on the same far port, and the same orientation when `orientations`), count matched
    modules plus connections whose both ends match, take the best seed, and divide by the larger
    of (modules + connections) of the two. For two trees seeded at their roots this is the
    largest common rooted subtree. Cost O(|a| * |b| * min(|a|, |b|)).
    """
    ta, tb = port_table(a), port_table(b)
    total = max(len(a.modules) + len(a.connections), len(b.modules) + len(b.connections))
    if total == 0:
        return 1.0
    best = 0
    for u in a.modules:
        for v in b.modules:
            if a.modules[u] == b.modules[v]:
                best = max(best, _grow(a, b, ta, tb, u, v, orientations))
    return round(best / total, 4)


def _grow(a: Configuration, b: Configuration, ta: dict, tb: dict, u: int, v: int,
          orientations: bool) -> int:
    """Matched modules plus matched connections of the correspondence grown from (u, v)."""
    match = {u: v}
    used = {v}
    queue = deque([u])
    while queue:
        x = queue.popleft()
        y = match[x]
        for p in PORTS:
            ea, eb = ta.get((x, p)), tb.get((y, p))
            if ea is None or eb is None:
                continue
            (x2, q, o), (y2, q2, o2) = ea, eb
            if q != q2 or (orientations and o != o2) or a.modules[x2] != b.modules[y2]:
                continue
            if x2 in match or y2 in used:
                continue
            match[x2] = y2
            used.add(y2)
            queue.append(x2)
    edges = 0
    for (x, p), (x2, q, o) in ta.items():
        if (x, p) < (x2, q) and x in match and x2 in match:
            eb = tb.get((match[x], p))
            if eb is not None and eb[0] == match[x2] and eb[1] == q and (
                    not orientations or eb[2] == o):
                edges += 1
    return len(match) + edges
