"""Canonical keys of configurations (the paper, Sec. 5): equal exactly when isomorphic.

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

Besides the key, `canonical_form` gives the modules in canonical position order, which is how
identification.py maps physical modules onto a catalog entry's: among automorphic orders the one
taken is fixed by the configuration's `anchor` (the host cable's module and port), never by IDs
(see `_anchored_order`); `automorphic_orders` lists all of them.
"""

from __future__ import annotations

import json
import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import NamedTuple

from conro_mj.robot.configuration import BELLY_DOWN, BELLY_UP, Configuration
from conro_mj.topology.graphs import ACTIVE_PORT, PORTS, PortEnd, PortRef, port_table

__all__ = ["KEY_VERSION", "CanonicalForm", "automorphic_orders", "canonical_form", "canonical_key"]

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
    """The canonical key of a configuration (see the module docstring).

    Args:
        config: the configuration (module types, connections; IDs and order do not matter).
        orientations: key in the multiconnection view, where a belly-up connection differs
            from a belly-down one.

    Returns:
        A string, equal for two configurations exactly when they are isomorphic in that view:
        a version, the view ("n" or "o"), the JSON list of module types, then each connected
        component's encoding ("T..." for a dock tree, "G..." otherwise), sorted, joined by "+".

    Two modules, 9's active port 1 docked into 5's port 3. The tree's pre-order from the
    module whose port 1 is free: its type ("m": one type only), its ports 2, 3, 4 in turn, a
    child module where one hangs (with that child's own three slots right after) or "-":

    >>> from conro_mj.robot.configuration import BELLY_UP, Configuration, Connection
    >>> pair = Configuration({5: "conro", 9: "conro"}, (Connection(9, 1, 5, 3),))
    >>> canonical_key(pair)
    'ck1|n|["conro"]|Tm.-.m.-.-.-.-'

    Other IDs, the same key; with `orientations`, each child's token says "d" (belly-down)
    or "u" (belly-up):

    >>> canonical_key(Configuration({1: "conro", 2: "conro"}, (Connection(2, 1, 1, 3),)))
    'ck1|n|["conro"]|Tm.-.m.-.-.-.-'
    >>> flipped = Configuration({5: "conro", 9: "conro"}, (Connection(9, 1, 5, 3, BELLY_UP),))
    >>> canonical_key(flipped, orientations=True)
    'ck1|o|["conro"]|Tm.-.um.-.-.-.-'

    A ring of three (each port 1 into the next one's port 3) is no dock tree: one token per
    module in breadth-first order, "label.far port" on each of its ports 1..4:

    >>> ring = Configuration({1: "conro", 2: "conro", 3: "conro"},
    ...                      (Connection(1, 1, 2, 3), Connection(2, 1, 3, 3),
    ...                       Connection(3, 1, 1, 3)))
    >>> canonical_key(ring)
    'ck1|n|["conro"]|Gm:1.3,-,2.1,-;m:2.3,-,0.1,-;m:0.3,-,1.1,-'
    """
    return canonical_form(config, orientations).key


def canonical_form(
    config: Configuration, orientations: bool = False, method: str = "auto"
) -> CanonicalForm:
    """Canonical key, canonical order and automorphism count of a configuration.

    Args:
        config: the configuration.
        orientations: the multiconnection view (see `canonical_key`).
        method: "auto" uses the tree form for dock trees and the traversal minimum
            elsewhere; "general" forces the traversal minimum everywhere (to cross-check the
            two in tests).

    Returns:
        A `CanonicalForm`: the key, the modules in canonical position order (components in
        key order) and |Aut|, the product over components times the factorial of each
        repeated component's multiplicity.

    Raises:
        ValueError: `method` is neither "auto" nor "general".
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
    best = _traverse(form.order[0], ctx, None).tokens
    orders = [form.order]
    for r in comps[0]:
        if r != form.order[0]:
            other = _traverse(r, ctx, best)
            if other.cmp == 0:
                orders.append(tuple(other.order))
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


class _Traversal(NamedTuple):
    """What `_traverse` found from one root.

    `cmp` is -1/0/+1 against the best encoding so far (-1 when there is none); on +1 the
    traversal stopped early and the rest is partial. `tokens` is the encoding, one token per
    module in visiting order; `order` the modules in that order; `labels` module -> position.
    """

    cmp: int
    tokens: list[str]
    order: list[int]
    labels: dict[int, int]


def _traverse(root: int, ctx: _Context, best: list[str] | None) -> _Traversal:
    """Breadth-first, port-ordered encoding from `root`, compared on the fly with `best`."""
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
                return _Traversal(cmp, tokens, order, labels)
        i += 1
    return _Traversal(cmp, tokens, order, labels)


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
        t = _traverse(r, ctx, best_tokens)
        if t.cmp == 0:  # equal encodings: m -> t.order[best_labels[m]] is an automorphism
            for m in comp:
                union(m, t.order[best_labels[m]])
        elif t.cmp < 0:
            best_tokens, best_root, best_labels = t.tokens, r, t.labels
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
    from_target = _traverse(target, ctx, None).order
    from_anchor = _traverse(anchor, ctx, None).order
    tau = dict(zip(from_target, from_anchor, strict=True))
    return [tau[m] for m in best_order]
