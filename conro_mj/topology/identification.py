"""Configuration identification (the paper, Sec. 5 and 6): canonical keys, catalog, mapping.

A configuration's canonical key is a string that is equal for two configurations exactly when
they are isomorphic: a bijection of modules that keeps module types, which port is joined to
which, and (with `orientations=True`, the multiconnection view) each connection's orientation.
Module IDs, their order (DFS order, host port) and the order of the connections do not matter.

How the key is made (no graph-isomorphism library is needed, because ports are labels):

- A connected *dock tree* (every connection joins a port 1 to a passive port, N-1 of them) has a
  unique module whose active port 1 is free. Its pre-order traversal from that root, children in
  port order 2, 3, 4, each slot written as a child or "-", is a complete canonical labelling:
  linear time, no automorphisms.
- Any other component (loops, non-dock links such as a passive-to-passive IR link) gets the
  minimum over candidate roots of a breadth-first, port-ordered traversal encoding. From a fixed
  root the traversal labels every module (each port holds at most one connection), so the
  encoding is canonical; candidate roots are the smallest class of a local invariant, traversals
  stop as soon as they exceed the best, and a root whose encoding equals the best yields an
  automorphism whose orbits are then skipped (a ring of N costs two traversals, not N).
- Components are keyed separately and sorted. The key starts with a version, the view ("n" or
  "o" for orientations) and the JSON list of module types.

`identify` looks the key up in a `Catalog` (a dict key -> `CatalogEntry`, so O(1) in the
catalog's size), maps physical modules to the entry's roles through the canonical positions
(for a symmetric robot, the automorphism is chosen from the configuration's `anchor`, the host
cable's module and port, or from tilt readings when the robot rests otherwise than its catalog
pose; never from IDs: see `_anchored_order` and `_by_pose`), and
for unknown configurations lists the nearest entries (see `similarity`). `feature_vector` is the
Sec. 6 heuristic, a pre-filter only.
"""

from __future__ import annotations

import json
import math
from collections import Counter, deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from conro_mj.errors import InputError
from conro_mj.robot.configuration import BELLY_DOWN, BELLY_UP, Configuration
from conro_mj.topology.graphs import (
    ACTIVE_PORT,
    PORTS,
    PortEnd,
    PortRef,
    configuration_from_matrix,
    configuration_matrix,
    port_table,
)

KEY_VERSION = "ck1"
_ORIENT_TOKEN = {BELLY_DOWN: "d", BELLY_UP: "u"}


# --- canonical form -------------------------------------------------------------------------


@dataclass(frozen=True)
class CanonicalForm:
    """A configuration's canonical key, its modules in canonical position order, |Aut|.

    `order[i]` is the physical module at canonical position i. Among the automorphic choices the
    one taken puts the anchor module (the host cable's; without one, the component's first
    module in the configuration's order) at the smallest canonical position it can occupy, and
    equal components are taken anchored one first, then in the configuration's order: the
    choice never depends on IDs (see `_anchored_order`).
    """

    key: str
    order: tuple[int, ...]
    automorphisms: int


@dataclass(frozen=True)
class _Context:
    table: dict[PortRef, PortEnd]
    token: dict[int, str]  # module -> type token
    orientations: bool

    def orient(self, o: str) -> str:
        return _ORIENT_TOKEN[o] if self.orientations else ""


def canonical_key(config: Configuration, orientations: bool = False) -> str:
    """The canonical key of a configuration (see the module docstring)."""
    return canonical_form(config, orientations).key


def canonical_form(
    config: Configuration, orientations: bool = False, method: str = "auto"
) -> CanonicalForm:
    """Canonical key, canonical order and automorphism count of a configuration.

    `method` "auto" uses the tree form for dock trees and the traversal minimum elsewhere;
    "general" forces the traversal minimum everywhere (to cross-check the two in tests).
    """
    if method not in ("auto", "general"):
        raise ValueError(f"method must be 'auto' or 'general', got {method!r}")
    ctx, types = _context(config, orientations)
    table = ctx.table
    rank = _rank(config)
    forms = []
    for comp in _components(config, table):
        anchor = _component_anchor(config, comp, rank)
        if method == "auto" and _is_dock_tree(comp, table):
            key, order, aut = _tree_form(comp, ctx)
        else:
            key, order, aut = _general_form(comp, ctx, anchor)
        first = -1 if config.anchor is not None and anchor == config.anchor[0] else rank[anchor]
        forms.append((key, first, order, aut))
    forms.sort(key=lambda f: (f[0], f[1]))
    automorphisms = math.prod(f[3] for f in forms)
    for multiplicity in Counter(f[0] for f in forms).values():
        automorphisms *= math.factorial(multiplicity)
    header = f"{KEY_VERSION}|{'o' if orientations else 'n'}|{json.dumps(types)}|"
    key = header + "+".join(f[0] for f in forms)
    order = tuple(m for f in forms for m in f[2])
    return CanonicalForm(key, order, automorphisms)


def _context(config: Configuration, orientations: bool) -> tuple[_Context, list[str]]:
    """The port table and type tokens a traversal needs, and the sorted module types."""
    types = sorted(set(config.modules.values()))
    if len(types) == 1:
        token = dict.fromkeys(config.modules, "m")
    else:
        index = {t: f"t{i}" for i, t in enumerate(types)}
        token = {m: index[t] for m, t in config.modules.items()}
    return _Context(port_table(config), token, orientations), types


def automorphic_orders(config: Configuration, orientations: bool = False
                       ) -> list[tuple[int, ...]]:
    """Every canonical order of a connected configuration, one per automorphism, sorted by
    where each puts the anchor module (so `canonical_form`'s own order comes first).

    A configuration of several components gets its one canonical order only: the choice by
    pose (`identify`'s `down`) is made for a single robot.
    """
    form = canonical_form(config, orientations)
    ctx, _ = _context(config, orientations)
    comps = _components(config, ctx.table)
    if form.automorphisms == 1 or len(comps) != 1:
        return [form.order]
    _, best, _, _ = _traverse(form.order[0], ctx, None)
    orders = [form.order]
    for r in comps[0]:
        if r != form.order[0]:
            cmp, _, order, _ = _traverse(r, ctx, best)
            if cmp == 0:
                orders.append(tuple(order))
    anchor = _component_anchor(config, comps[0], _rank(config))
    return sorted(orders, key=lambda o: o.index(anchor))


def _rank(config: Configuration) -> dict[int, int]:
    """Each module's position in the configuration's order (discovery order), then the rest."""
    rank = {m: i for i, m in enumerate(m for m in config.order if m in config.modules)}
    for m in config.modules:
        rank.setdefault(m, len(rank))
    return rank


def _component_anchor(config: Configuration, comp: list[int], rank: dict[int, int]) -> int:
    """The module every automorphic choice in `comp` is made from: the host cable's module,
    else the component's first module in the configuration's order (for a discovered robot,
    discovery starts at the host cable's module, so the two agree)."""
    if config.anchor is not None and config.anchor[0] in comp:
        return config.anchor[0]
    return min(comp, key=rank.__getitem__)


def _components(config: Configuration, table: dict[PortRef, PortEnd]) -> list[list[int]]:
    """Connected components (lists of module IDs), in the configuration's module order."""
    seen: set[int] = set()
    comps = []
    for start in config.modules:
        if start in seen:
            continue
        seen.add(start)
        comp, queue = [], deque([start])
        while queue:
            m = queue.popleft()
            comp.append(m)
            for p in PORTS:
                end = table.get((m, p))
                if end is not None and end[0] not in seen:
                    seen.add(end[0])
                    queue.append(end[0])
        comps.append(comp)
    return comps


def _is_dock_tree(comp: list[int], table: dict[PortRef, PortEnd]) -> bool:
    """True when every connection of the component is a dock and there are N-1 of them."""
    ends = 0
    for m in comp:
        for p in PORTS:
            end = table.get((m, p))
            if end is not None:
                if (p == ACTIVE_PORT) == (end[1] == ACTIVE_PORT):
                    return False
                ends += 1
    return ends == 2 * (len(comp) - 1)


def _tree_form(comp: list[int], ctx: _Context) -> tuple[str, list[int], int]:
    """Pre-order encoding of a dock tree from its free-port-1 root, children in port order."""
    root = next(m for m in comp if (m, ACTIVE_PORT) not in ctx.table)
    tokens: list[str] = []
    order: list[int] = []
    stack: list[tuple[int, str] | None] = [(root, "")]
    while stack:
        item = stack.pop()
        if item is None:
            tokens.append("-")
            continue
        m, o = item
        order.append(m)
        tokens.append(o + ctx.token[m])
        for p in (4, 3, 2):
            end = ctx.table.get((m, p))
            stack.append(None if end is None else (end[0], ctx.orient(end[2])))
    return "T" + ".".join(tokens), order, 1


def _traverse(
    root: int, ctx: _Context, best: list[str] | None
) -> tuple[int, list[str], list[int], dict[int, int]]:
    """Breadth-first, port-ordered encoding from `root`, compared on the fly with `best`.

    Returns (cmp, tokens, order, labels) with cmp -1/0/+1 against `best` (-1 when there is no
    best). On +1 the traversal stopped early and the rest is partial.
    """
    labels = {root: 0}
    order = [root]
    tokens: list[str] = []
    cmp = 0 if best is not None else -1
    i = 0
    while i < len(order):
        m = order[i]
        slots = []
        for p in PORTS:
            end = ctx.table.get((m, p))
            if end is None:
                slots.append("-")
                continue
            n, q, o = end
            if n not in labels:
                labels[n] = len(order)
                order.append(n)
            slots.append(f"{labels[n]}.{q}{ctx.orient(o)}")
        tok = ctx.token[m] + ":" + ",".join(slots)
        tokens.append(tok)
        if cmp == 0 and tok != best[i]:
            cmp = -1 if tok < best[i] else 1
            if cmp > 0:
                return cmp, tokens, order, labels
        i += 1
    return cmp, tokens, order, labels


def _root_candidates(comp: list[int], ctx: _Context) -> list[int]:
    """The smallest class of modules by a local invariant (type, per-port far port and type)."""
    classes: dict[str, list[int]] = {}
    for m in comp:
        sig = [ctx.token[m]]
        for p in PORTS:
            end = ctx.table.get((m, p))
            sig.append("-" if end is None else
                       f"{end[1]}{ctx.orient(end[2])}{ctx.token[end[0]]}")
        classes.setdefault(",".join(sig), []).append(m)
    _, members = min(classes.items(), key=lambda kv: (len(kv[1]), kv[0]))
    return sorted(members)


def _general_form(comp: list[int], ctx: _Context, anchor: int) -> tuple[str, list[int], int]:
    """Minimum traversal encoding over candidate roots, pruning roots by found automorphisms;
    the order is the automorphic one that puts `anchor` first it can (`_anchored_order`)."""
    parent = {m: m for m in comp}
    size = dict.fromkeys(comp, 1)
    done = dict.fromkeys(comp, False)

    def find(m: int) -> int:
        while parent[m] != m:
            parent[m] = parent[parent[m]]
            m = parent[m]
        return m

    def union(a: int, b: int) -> None:
        a, b = find(a), find(b)
        if a != b:
            if size[a] < size[b]:
                a, b = b, a
            parent[b] = a
            size[a] += size[b]
            done[a] = done[a] or done[b]

    best_tokens: list[str] | None = None
    best_root = comp[0]
    best_labels: dict[int, int] = {}
    for r in _root_candidates(comp, ctx):
        if done[find(r)]:
            continue  # automorphic to a root already traversed: same encoding
        cmp, tokens, order, labels = _traverse(r, ctx, best_tokens)
        if cmp == 0:  # equal encodings: m -> order[best_labels[m]] is an automorphism
            for m in comp:
                union(m, order[best_labels[m]])
        elif cmp < 0:
            best_tokens, best_root, best_labels = tokens, r, labels
        done[find(r)] = True
    orbit_root = find(best_root)
    optimal = [m for m in comp if find(m) == orbit_root]
    best_order = sorted(best_labels, key=best_labels.__getitem__)
    anchor_orbit = [m for m in comp if find(m) == find(anchor)]
    order = _anchored_order(best_order, best_labels, anchor_orbit, anchor, ctx)
    return "G" + ";".join(best_tokens), order, len(optimal)


def _anchored_order(best_order: list[int], best_labels: dict[int, int], anchor_orbit: list[int],
                    anchor: int, ctx: _Context) -> list[int]:
    """The canonical order, among the automorphic ones, that gives `anchor` the smallest
    canonical position its orbit allows.

    Every automorphism is a canonical order; they differ in where they put the anchor, which
    can go to the position of any module of its orbit. The smallest such position `target`
    has; the automorphism tau taking `target` to `anchor` (read off two traversals, equal
    because the two are in one orbit) maps the best order onto the wanted one. The union-find
    classes are the group's orbits: the automorphisms found generate it, as they take the best
    root to every optimal root and the group acts freely on them.
    """
    target = min(anchor_orbit, key=best_labels.__getitem__)
    if target == anchor:
        return best_order
    _, _, from_target, _ = _traverse(target, ctx, None)
    _, _, from_anchor, _ = _traverse(anchor, ctx, None)
    tau = dict(zip(from_target, from_anchor, strict=True))
    return [tau[m] for m in best_order]


# --- catalog ---------------------------------------------------------------------------------


@dataclass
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
    """

    def __init__(self, entries: Iterable[CatalogEntry] = (), orientations: bool = False):
        self.orientations = orientations
        self.by_key: dict[str, CatalogEntry] = {}
        self._forms: dict[str, CanonicalForm] = {}
        for entry in entries:
            self.add(entry)

    def add(self, entry: CatalogEntry) -> str:
        """Index an entry; returns its key. Raises InputError on bad roles or a duplicate."""
        unknown = set(entry.roles) - set(entry.configuration.modules)
        if unknown:
            raise InputError(f"catalog entry {entry.name!r}: roles name modules "
                             f"{sorted(unknown)} that are not in its configuration")
        form = canonical_form(entry.configuration, self.orientations)
        other = self.by_key.get(form.key)
        if other is not None:
            raise InputError(f"catalog entries {other.name!r} and {entry.name!r} are the same "
                             f"configuration (key {form.key[:60]}...)")
        self.by_key[form.key] = entry
        self._forms[form.key] = form
        return form.key

    def lookup(self, key: str) -> CatalogEntry | None:
        """The entry with this canonical key, or None."""
        return self.by_key.get(key)

    def form(self, key: str) -> CanonicalForm:
        """The canonical form of the entry with this key (for the module mapping)."""
        return self._forms[key]

    def __len__(self) -> int:
        return len(self.by_key)

    def __iter__(self):
        return iter(self.by_key.values())

    def __contains__(self, key: object) -> bool:
        return key in self.by_key


# --- identification --------------------------------------------------------------------------


@dataclass
class Identification:
    """What `identify` found.

    `match` is the catalog entry's name (None when unknown); `mapping` maps each physical
    module ID to its role in that entry; `automorphisms` counts the configuration's symmetries
    (the mapping is one choice among that many, made from the anchor); `nearest` lists
    (name, score) of the closest entries when unknown, best first. `anchored` tells whether
    the physical anchor (host module and port) was mapped onto the reference's own anchor:
    None when one of the two has no anchor, False when the anchor's orbit cannot reach it and
    the fallback rule decided (see `canonical_form`). `chosen_by` says what picked the
    automorphism: "structure" (there is only one), "anchor" or "pose" (the tilt readings).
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
    """A Configuration from a Configuration, a configuration matrix (numpy array), or anything
    with a `.configuration()` method (e.g. a discovery result)."""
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

    `config`: a Configuration, a configuration matrix, or an object with `.configuration()`.
    `catalog`: a Catalog (its view is used), or a dict/iterable of CatalogEntry (re-indexed in
    the view `orientations`, default False). On a match, the mapping sends physical module
    `order[i]` of the canonical form to the reference module at the same canonical position,
    then through the entry's roles. Both orders put their anchor as early as its orbit allows,
    so a physical anchor in the orbit of the reference's anchor is mapped onto it. `down`
    (tilt readings, module -> gravity direction in its frame, as the robot senses them)
    lets a symmetric robot resting otherwise than the catalog pose take the automorphism
    that matches the entry's reference pose (`CatalogEntry.down`) instead. When
    unknown, `nearest` lists up to that many entries by `similarity` (best first, ties by
    name).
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


# --- the feature vector of Sec. 6 -------------------------------------------------------------


@dataclass(frozen=True)
class FeatureVector:
    """Sec. 6's features of a configuration matrix C2: a pre-filter, never the final word.

    Equal for isomorphic configurations (the characteristic polynomial is computed exactly in
    integers and the spectrum is derived from it, so permuting C2 cannot change a rounding);
    unequal vectors prove non-isomorphism, equal ones prove nothing.
    """

    vertices: int
    edges: int
    determinant: int
    spectrum: tuple[tuple[float, float], ...]
    charpoly: tuple[int, ...]


def characteristic_polynomial(a: np.ndarray) -> tuple[int, ...]:
    """Exact integer coefficients of det(xI - A), highest degree first (Faddeev-LeVerrier).

    Runs in int64 while the intermediate values are provably small enough, else in Python ints.
    """
    a = np.asarray(a)
    n = a.shape[0]
    ai = a.astype(np.int64)
    row_bound = int(np.abs(ai).sum(axis=1).max()) if n else 0
    coeffs = [1]
    m = np.zeros((n, n), dtype=np.int64)
    ident = np.eye(n, dtype=np.int64)
    use_obj = False
    for k in range(1, n + 1):
        if not use_obj and (int(np.abs(m).max(initial=0)) + abs(coeffs[-1])) * max(
                row_bound, 1) ** 2 * n > 2 ** 62:
            use_obj = True
            ai = ai.astype(object)
            m = m.astype(object)
            ident = ident.astype(object)
        m = ai @ m + coeffs[-1] * ident
        tr = int(np.trace(ai @ m))
        if tr % k:
            raise ArithmeticError("Faddeev-LeVerrier: trace not divisible (overflow?)")
        coeffs.append(-tr // k)
    return tuple(int(c) for c in coeffs)


def _poly_divmod(num: list[Fraction], den: list[Fraction]) -> tuple[list, list]:
    """Quotient and remainder of polynomials (coefficient lists, highest degree first)."""
    num = list(num)
    q = []
    while len(num) >= len(den):
        f = num[0] / den[0]
        q.append(f)
        for i, d in enumerate(den):
            num[i] -= f * d
        num.pop(0)
    while num and num[0] == 0:
        num.pop(0)
    return q, num


def _poly_gcd(a: list[Fraction], b: list[Fraction]) -> list[Fraction]:
    """Monic greatest common divisor (Euclid over the rationals)."""
    while b:
        a, b = b, _poly_divmod(a, b)[1]
    return [c / a[0] for c in a]


def _derivative(a: list[Fraction]) -> list[Fraction]:
    n = len(a) - 1
    return [c * (n - i) for i, c in enumerate(a[:-1])]


def _squarefree(poly: tuple[int, ...]) -> list[tuple[list[Fraction], int]]:
    """Yun's square-free factorisation: [(monic factor, multiplicity), ...], degree >= 1."""
    f = [Fraction(c) for c in poly]
    a = _poly_gcd(f, _derivative(f))
    b = _poly_divmod(f, a)[0]
    c = _poly_divmod(_derivative(f), a)[0]
    d = _poly_sub(c, _derivative(b))
    factors, i = [], 1
    while len(b) > 1:
        a = _poly_gcd(b, d) if d else [x / b[0] for x in b]
        if len(a) > 1:
            factors.append((a, i))
        b = _poly_divmod(b, a)[0]
        c = _poly_divmod(d, a)[0] if d else []
        d = _poly_sub(c, _derivative(b))
        i += 1
    return factors


def _poly_sub(a: list[Fraction], b: list[Fraction]) -> list[Fraction]:
    n = max(len(a), len(b))
    a = [Fraction(0)] * (n - len(a)) + list(a)
    b = [Fraction(0)] * (n - len(b)) + list(b)
    out = [x - y for x, y in zip(a, b, strict=True)]
    while out and out[0] == 0:
        out.pop(0)
    return out


_EXACT_SPECTRUM_MAX_DEGREE = 160


def _spectrum(poly: tuple[int, ...]) -> list[complex]:
    """Roots of an integer polynomial with multiplicity; square-free factors first (so repeated
    roots come out exact to rounding), plain numpy roots above a degree where that is slow."""
    core = _strip_trailing(poly)
    roots: list[complex] = [0j] * (len(poly) - len(core))
    if len(core) <= 1:
        return roots
    if len(core) > _EXACT_SPECTRUM_MAX_DEGREE:
        return roots + [complex(z) for z in np.roots(np.array(core, dtype=float))]
    for factor, mult in _squarefree(core):
        if len(factor) > 1:
            zs = np.roots(np.array([float(c) for c in factor]))
            roots += [complex(z) for z in zs] * mult
    return roots


def _strip_trailing(poly: tuple[int, ...]) -> tuple[int, ...]:
    """The polynomial divided by the largest power of x that divides it."""
    end = len(poly)
    while end > 1 and poly[end - 1] == 0:
        end -= 1
    return tuple(poly[:end])


def feature_vector(
    config_or_matrix: Configuration | np.ndarray, decimals: int = 6
) -> FeatureVector:
    """The feature vector of C2: vertex and edge counts, determinant, rounded sorted spectrum."""
    if isinstance(config_or_matrix, Configuration):
        c = configuration_matrix(config_or_matrix)
    else:
        c = np.asarray(config_or_matrix)
        if c.ndim != 2 or c.shape[0] != c.shape[1]:
            raise ValueError(f"configuration matrix must be square, got shape {c.shape}")
    n = c.shape[0]
    poly = characteristic_polynomial(c)
    determinant = (-1) ** n * poly[-1]
    spectrum = sorted((round(float(z.real), decimals) + 0.0, round(float(z.imag), decimals) + 0.0)
                      for z in _spectrum(poly))
    return FeatureVector(n, int(np.count_nonzero(c)), int(determinant), tuple(spectrum), poly)


__all__ = [
    "KEY_VERSION", "CanonicalForm", "Catalog", "CatalogEntry", "FeatureVector", "Identification",
    "as_configuration", "automorphic_orders", "canonical_form", "canonical_key",
    "characteristic_polynomial", "feature_vector", "identify", "module_correspondence",
    "similarity",
]
