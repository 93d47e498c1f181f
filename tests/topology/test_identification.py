"""Canonical keys, catalog lookup, module mapping and the Sec. 6 feature vector."""

import dataclasses
import doctest
import importlib
import itertools
import pkgutil
import random
from collections import defaultdict

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import conro_mj.topology
from conro_mj.robot.configuration import BELLY_DOWN, BELLY_UP, Configuration, Connection
from conro_mj.topology import canonical, features, identification
from conro_mj.topology.enumerate import enumerate_configurations, random_tree, relabelled, ring
from conro_mj.topology.graphs import (
    PASSIVE_PORTS,
    PORTS,
    configuration_from_matrix,
    configuration_matrix,
    matching_graph,
    port_table,
    vf2pp_isomorphic,
)
from conro_mj.topology.identification import (
    Catalog,
    CatalogEntry,
    automorphic_orders,
    canonical_form,
    canonical_key,
    characteristic_polynomial,
    feature_vector,
    identify,
    module_correspondence,
    similarity,
)
from tests.paper import FIG9_C2, QUADRUPED

SETTINGS = settings(max_examples=150, deadline=None)

QUADRUPED_ROLES = {7: "front_spine", 2: "rear_spine", 3: "front_left", 9: "front_right",
                   1: "rear_left", 5: "rear_right"}


def snake(n: int) -> Configuration:
    return Configuration({i: "conro" for i in range(n)},
                         tuple(Connection(i + 1, 1, i, 3) for i in range(n - 1)))


def catalog() -> Catalog:
    return Catalog([
        CatalogEntry("quadruped", QUADRUPED, QUADRUPED_ROLES),
        CatalogEntry("snake6", snake(6), {i: f"seg{i}" for i in range(6)}),
        CatalogEntry("loop6", ring(6), {i: f"link{i}" for i in range(6)}),
        CatalogEntry("loop8", ring(8)),
    ])


def keys_agree_with_vf2pp(a: Configuration, b: Configuration, orientations: bool) -> None:
    same_key = canonical_key(a, orientations) == canonical_key(b, orientations)
    assert same_key == vf2pp_isomorphic(a, b, orientations)


def subtree(config: Configuration, top: int) -> set[int]:
    """Modules below `top` (itself included) in a dock tree."""
    children = defaultdict(list)
    for c in config.connections:
        children[c.b].append(c.a)
    out, stack = set(), [top]
    while stack:
        m = stack.pop()
        out.add(m)
        stack += children[m]
    return out


def with_loop(config: Configuration, rng: random.Random) -> Configuration:
    """Close a loop: the root's free port 1 into a random free passive port of another module."""
    root = next(m for m in config.modules if config.ports()[m][0] is None)
    free = [(m, p) for m, ports in config.ports().items() if m != root
            for p in PASSIVE_PORTS if ports[p - 1] is None]
    m, p = rng.choice(free)
    return Configuration(config.modules, config.connections + (Connection(root, 1, m, p),))


# --- invariance and separation; loops and odd connections ---------------------------------------


class TestCanonicalKey:
    """canonical_key: equal exactly for isomorphic configurations (checked against VF2++)."""

    @SETTINGS
    @given(st.integers(1, 25), st.integers(0, 10**6), st.booleans())
    def test_relabelling_keeps_key(self, n, seed, orientations):
        config = random_tree(n, seed, orientations=orientations)
        other = relabelled(config, seed + 1)
        assert canonical_key(config, orientations) == canonical_key(other, orientations)
        # and the canonical orders line the two up: position i of one is position i of the
        # other, so mapping one's connections through them gives the other's, port for port
        fa, fb = canonical_form(config, orientations), canonical_form(other, orientations)
        ren = dict(zip(fa.order, fb.order, strict=True))

        def ends(conf, rename=lambda m: m):
            return {(frozenset({(rename(c.a), c.port_a), (rename(c.b), c.port_b)}),
                     c.orientation if orientations else None) for c in conf.connections}

        assert ends(config, ren.__getitem__) == ends(other)

    @SETTINGS
    @given(st.integers(2, 12), st.integers(0, 10**6), st.booleans())
    def test_single_dock_change_changes_key_unless_isomorphic(self, n, seed, orientations):
        rng = random.Random(seed)
        config = random_tree(n, rng, orientations=orientations)
        k = rng.randrange(len(config.connections))
        c = config.connections[k]
        if orientations and rng.random() < 0.5:
            flipped = BELLY_UP if c.orientation == BELLY_DOWN else BELLY_DOWN
            new = Connection(c.a, c.port_a, c.b, c.port_b, flipped)
        else:
            below = subtree(config, c.a)
            ports = config.ports()
            free = [(m, p) for m in config.modules if m not in below
                    for p in PASSIVE_PORTS if ports[m][p - 1] is None]
            m, p = rng.choice(free)
            new = Connection(c.a, 1, m, p, c.orientation)
        changed = Configuration(config.modules,
                                config.connections[:k] + (new,) + config.connections[k + 1:])
        keys_agree_with_vf2pp(config, changed, orientations)
        keys_agree_with_vf2pp(relabelled(config, seed), changed, orientations)

    def test_tree_and_general_paths_agree_on_all_small_trees(self):
        """Both key paths separate all 341 trees of <= 5 modules and agree on relabelled copies."""
        e = enumerate_configurations(5)
        for level in e.configurations.values():
            general = {canonical_form(c, method="general").key for c in level}
            assert len(general) == len(level)
            for i, c in enumerate(level[:60]):
                other = relabelled(c, i)
                assert canonical_form(other, method="general").key == canonical_form(
                    c, method="general").key
                assert canonical_form(c, method="general").automorphisms == 1

    def test_random_pairs_against_vf2pp(self):
        rng = random.Random(4)
        pool = [random_tree(6, rng) for _ in range(40)]
        pool += [relabelled(c, i) for i, c in enumerate(pool[:20])]
        for a, b in itertools.combinations(pool, 2):
            keys_agree_with_vf2pp(a, b, False)
            general = canonical_form(a, method="general").key == canonical_form(
                b, method="general").key
            assert general == (canonical_key(a) == canonical_key(b))

    def test_rings(self):
        r6, r8 = ring(6), ring(8)
        assert canonical_key(r6) == canonical_key(relabelled(r6, 1))
        assert canonical_key(r8) == canonical_key(relabelled(r8, 2))
        assert canonical_key(r6) != canonical_key(r8)
        assert canonical_form(r6).automorphisms == 6
        assert canonical_form(r8).automorphisms == 8
        result = identify(relabelled(r8, 3), catalog())
        assert result.match == "loop8" and result.automorphisms == 8
        assert identify(relabelled(r6, 3), catalog()).match == "loop6"

    def test_random_loops_against_vf2pp(self):
        rng = random.Random(7)
        pool = [with_loop(random_tree(n, rng), rng) for n in (3, 4, 4, 5) for _ in range(10)]
        pool += [relabelled(c, i) for i, c in enumerate(pool[:15])]
        for a, b in itertools.combinations(pool, 2):
            keys_agree_with_vf2pp(a, b, False)

    def test_loop_automorphisms_against_vf2pp(self):
        rng = random.Random(11)
        configs = [ring(4), ring(5)] + [with_loop(random_tree(5, rng), rng) for _ in range(10)]
        for c in configs:
            g = matching_graph(c)
            count = sum(1 for _ in nx.vf2pp_all_isomorphisms(g, g, node_label="label"))
            assert canonical_form(c).automorphisms == count

    def test_non_dock_links_are_encoded(self):
        """An IR link passive-to-passive (port 2 <-> 3), as discovery may report, never crashes."""
        base = snake(4)
        link = Configuration(base.modules, base.connections + (Connection(0, 2, 3, 3),))
        assert canonical_key(link) != canonical_key(base)
        assert canonical_key(link) == canonical_key(relabelled(link, 5))
        other = Configuration(base.modules, base.connections + (Connection(0, 4, 3, 3),))
        keys_agree_with_vf2pp(link, other, False)
        ones = Configuration({0: "c", 1: "c"}, (Connection(0, 1, 1, 1),))
        assert canonical_form(ones).automorphisms == 2

    def test_disconnected_configurations(self):
        spare = Configuration({**QUADRUPED.modules, 42: "conro"}, QUADRUPED.connections)
        assert canonical_key(spare) != canonical_key(QUADRUPED)
        assert canonical_key(spare) == canonical_key(relabelled(spare, 3))
        pair = Configuration({0: "conro", 1: "conro"}, ())
        assert canonical_form(pair).automorphisms == 2
        assert canonical_form(Configuration({}, ())).automorphisms == 1

    def test_types_are_part_of_the_key(self):
        a = Configuration({0: "conro", 1: "heavy"}, (Connection(1, 1, 0, 3),))
        b = Configuration({0: "heavy", 1: "conro"}, (Connection(1, 1, 0, 3),))
        assert canonical_key(a) != canonical_key(b)
        assert canonical_key(a) == canonical_key(relabelled(a, 1))


# --- identification and mapping ------------------------------------------------------------------


class TestIdentify:
    """identify: the catalogue entry and the module-to-role mapping of a robot."""

    def test_quadruped_mapping_after_relabelling(self):
        rng = random.Random(9)
        for seed in range(5):
            physical = relabelled(QUADRUPED, rng.randrange(10**6))
            result = identify(physical, catalog())
            assert result.match == "quadruped"
            assert result.automorphisms == 1
            ref = module_correspondence(physical, QUADRUPED)
            assert result.mapping == {m: QUADRUPED_ROLES[ref[m]] for m in physical.modules}
            # the mapping is an isomorphism: port-for-port the same connections
            assert {(ref[c.a], c.port_a, ref[c.b], c.port_b) for c in physical.connections} | {
                (ref[c.b], c.port_b, ref[c.a], c.port_a) for c in physical.connections} >= {
                (c.a, c.port_a, c.b, c.port_b) for c in QUADRUPED.connections}
            del seed

    def test_quadruped_legs_by_hand(self):
        """Renamed 2->20, 7->70, 3->30, 9->90, 1->10, 5->50: each keeps its role."""
        ren = {2: 20, 7: 70, 3: 30, 9: 90, 1: 10, 5: 50}
        physical = Configuration(
            {ren[m]: t for m, t in QUADRUPED.modules.items()},
            tuple(Connection(ren[c.a], c.port_a, ren[c.b], c.port_b)
                  for c in QUADRUPED.connections),
            (90, 10, 20, 30, 70, 50))
        result = identify(physical, catalog())
        assert result.mapping == {ren[m]: role for m, role in QUADRUPED_ROLES.items()}

    def test_identify_paper_matrix_and_discovery_like_objects(self):
        c2 = FIG9_C2  # typed in from the paper, rows 2, 7, 3, 9, 1, 5
        result = identify(c2, catalog())
        assert result.match == "quadruped"
        config = configuration_from_matrix(c2, ids=[2, 7, 3, 9, 1, 5])

        class Discovered:
            def configuration(self):
                return config

        assert identify(Discovered(), catalog()).mapping == QUADRUPED_ROLES
        with pytest.raises(TypeError, match="cannot identify"):
            identify("quadruped", catalog())

    def test_symmetric_mapping_is_deterministic_and_an_isomorphism(self):
        physical = relabelled(ring(6), 17)
        first = identify(physical, catalog())
        assert first.mapping == identify(physical, catalog()).mapping
        ref = module_correspondence(physical, ring(6))
        assert first.mapping == {m: f"link{ref[m]}" for m in physical.modules}
        # no anchor: the first module of the configuration's order stands in for it, never an ID
        assert canonical_form(physical).order[0] == physical.order[0]
        for c in physical.connections:
            assert ring(6).ports()[ref[c.a]][c.port_a - 1] == ref[c.b]

    def test_unknown_lists_nearest(self):
        three_legs = Configuration(
            {m: "conro" for m in (2, 7, 3, 9, 1)},
            tuple(c for c in QUADRUPED.connections if c.a != 5))
        result = identify(three_legs, catalog())
        assert result.match is None and result.mapping == {}
        assert result.nearest[0][0] == "quadruped"
        assert 0 < result.nearest[0][1] < 1
        scores = [s for _, s in result.nearest]
        assert scores == sorted(scores, reverse=True)
        assert similarity(QUADRUPED, relabelled(QUADRUPED, 2)) == 1.0
        assert result.to_json()["match"] is None
        assert result.as_dict() == result.to_json()  # the old name


class TestCatalog:
    """Catalog: its views, errors and read-only index."""

    def test_catalog_views_and_errors(self):
        with pytest.raises(ValueError, match="same configuration"):
            Catalog([CatalogEntry("a", snake(3)), CatalogEntry("b", relabelled(snake(3), 1))])
        with pytest.raises(ValueError, match="roles name modules"):
            Catalog([CatalogEntry("a", snake(3), {5: "x"})])
        up = Configuration({0: "conro", 1: "conro"}, (Connection(1, 1, 0, 3, BELLY_UP),))
        down = Configuration({0: "conro", 1: "conro"}, (Connection(1, 1, 0, 3, BELLY_DOWN),))
        multi = Catalog([CatalogEntry("up", up), CatalogEntry("down", down)], orientations=True)
        assert identify(relabelled(up, 1), multi).match == "up"
        assert identify(down, multi).match == "down"
        with pytest.raises(ValueError, match="same configuration"):
            Catalog([CatalogEntry("up", up), CatalogEntry("down", down)])
        plain = {e_key: e for e_key, e in catalog().by_key.items()}
        assert identify(QUADRUPED, plain).match == "quadruped"
        assert identify(QUADRUPED).match is None

    def test_catalog_index_and_results_are_read_only(self):
        cat = catalog()
        with pytest.raises(TypeError):
            cat.by_key["x"] = CatalogEntry("x", snake(2))  # entries go in through add()
        assert "x" not in cat and len(cat.by_key) == len(cat) == 4
        cat.add(CatalogEntry("snake2", snake(2)))
        assert len(cat.by_key) == 5  # the view follows the index
        who = identify(QUADRUPED, cat)
        with pytest.raises(dataclasses.FrozenInstanceError):
            who.match = "snake6"
        with pytest.raises(dataclasses.FrozenInstanceError):
            who.entry.name = "other"


MOVED = [(m, n) for m in (canonical, features) for n in m.__all__]


@pytest.mark.parametrize("module, name", MOVED, ids=[f"{m.__name__}.{n}" for m, n in MOVED])
def test_moved_names_are_the_same_objects_through_identification(module, name):
    assert getattr(identification, name) is getattr(module, name)
    assert name in identification.__all__


TOPOLOGY_MODULES = sorted(m.name for m in pkgutil.iter_modules(conro_mj.topology.__path__))


@pytest.mark.parametrize("name", TOPOLOGY_MODULES)
def test_docstring_examples_hold(name):
    module = importlib.import_module(f"conro_mj.topology.{name}")
    result = doctest.testmod(module)
    assert result.failed == 0
    if name == "canonical":  # canonical_key shows what a key looks like
        assert result.attempted > 0


# --- the feature vector of Sec. 6 ----------------------------------------------------------


def unicyclic(level: list[Configuration]) -> list[Configuration]:
    """Every one-loop configuration (N docks on N modules) from the trees of a level: the
    root's free port 1 into each free passive port of another module, deduplicated by key."""
    out = {}
    for c in level:
        ports = c.ports()
        root = next(m for m in c.modules if ports[m][0] is None)
        for m in c.modules:
            for p in PASSIVE_PORTS:
                if m != root and ports[m][p - 1] is None:
                    loop = Configuration(c.modules, c.connections + (Connection(root, 1, m, p),))
                    out.setdefault(canonical_key(loop), loop)
    return list(out.values())


def collision_stats(configs: list[Configuration]) -> tuple[int, int, int, int]:
    """(configurations, distinct feature vectors, colliding groups, largest group); checks on
    the way that a relabelled, reordered copy gets the same vector (no false rejection)."""
    groups = defaultdict(int)
    for i, config in enumerate(configs):
        fv = feature_vector(config)
        if i % 5 == 0:
            assert feature_vector(relabelled(config, i)) == fv
        groups[fv] += 1
    sizes = list(groups.values())
    return len(configs), len(groups), sum(1 for s in sizes if s > 1), max(sizes)


class TestFeatureVector:
    """feature_vector and the characteristic polynomial: fields and collisions."""

    def test_characteristic_polynomial_exact(self):
        rng = np.random.default_rng(1)
        a = rng.integers(0, 2, (8, 8))
        assert characteristic_polynomial(a) == tuple(int(round(c)) for c in np.poly(a))
        ones = np.ones((40, 40), dtype=int)  # overflows int64: falls back to Python ints
        assert characteristic_polynomial(ones) == (1, -40) + (0,) * 39

    def test_feature_vector_fields(self):
        fv = feature_vector(QUADRUPED)
        assert fv.vertices == 24 and fv.edges == 6 * 6 + 2 * 5
        assert fv.determinant == 0
        assert sorted({round(re) for re, _ in fv.spectrum}) == [-1, 0, 1]
        assert fv == feature_vector(configuration_matrix(QUADRUPED))

    def test_feature_vector_collisions_trees(self):
        """Collision search over all 1772 trees of 1..6 modules: 6 distinct feature vectors, one
        per size. Every Conro tree of N modules has the same C2 spectrum, x^(2N+2) (x^2 - 1)^(N-1):
        the module digraphs are acyclic, so in a tree the only cycles of C2's digraph are the
        2-cycles of the connections, and they are vertex-disjoint. The Sec. 6 vector tells nothing
        but size.
        """
        e = enumerate_configurations(6)
        for n, level in e.configurations.items():
            assert collision_stats(level) == (len(level), 1, int(len(level) > 1), len(level))
            x = (1,) + (0,) * (2 * n + 2)
            poly = np.polynomial.polynomial.polypow([-1, 0, 1], n - 1)[::-1]  # (x^2 - 1)^(n-1)
            expected = np.convolve(poly, x)
            assert feature_vector(level[-1]).charpoly == tuple(int(c) for c in expected)

    def test_feature_vector_collisions_loops(self):
        """Collision search over all one-loop configurations of 2..5 modules (1103 of them). Found:
        2 modules: 6 configurations, 5 vectors (1 colliding group, largest 2); 3: 29, 15 (9 groups,
        largest 3); 4: 162, 32 (26, 15); 5: 906, 57 (50, 75). With loops C2's spectrum says more,
        but far from enough to identify.

        REGRESSION VALUES: these numbers were found by this code and are not derived
        independently; the test pins them so that a change shows up. What is checked
        independently here is only that a relabelled copy gets the same vector."""
        e = enumerate_configurations(5)
        found = {n: collision_stats(unicyclic(e.configurations[n])) for n in (2, 3, 4, 5)}
        assert found == {2: (6, 5, 1, 2), 3: (29, 15, 9, 3), 4: (162, 32, 26, 15),
                         5: (906, 57, 50, 75)}


# --- symmetric robots: the anchor and the pose choose the automorphism ----------------------


def anchored(config: Configuration, anchor: tuple[int, int]) -> Configuration:
    return Configuration(config.modules, config.connections, config.order, anchor)


def rotated(n: int, k: int) -> dict[int, int]:
    """Ring module i -> module i + k: the rotation that carries an anchor from 0 to k."""
    return {i: (i + k) % n for i in range(n)}


def ring_entry(n: int) -> Catalog:
    ref = anchored(ring(n), (0, 2))
    return Catalog([CatalogEntry(f"ring{n}", ref, {i: f"link{i}" for i in range(n)})])


def _renaming(a: Configuration, b: Configuration) -> list[int]:
    """b's IDs for a's modules, when b is `relabelled(a, seed)` (read off the ring's docks)."""
    corr = {}
    start_a, start_b = a.anchor[0], b.anchor[0]
    ta, tb = port_table(a), port_table(b)
    stack = [(start_a, start_b)]
    while stack:
        x, y = stack.pop()
        if x in corr:
            continue
        corr[x] = y
        for p in PORTS:
            if (x, p) in ta:
                stack.append((ta[x, p][0], tb[y, p][0]))
    return [corr[m] for m in a.modules]


def ring_with_two_legs() -> Configuration:
    """A ring of 8 with a leg docked into port 2 of modules 0 and 4: |Aut| = 2."""
    legs = (Connection(8, 1, 0, 2), Connection(9, 1, 4, 2))
    r = ring(8)
    return Configuration({**r.modules, 8: "conro", 9: "conro"}, r.connections + legs)


def ring_down(n: int, k: int = 0) -> dict[int, tuple[float, float, float]]:
    """Tilt readings of a ring standing upright with module k at the bottom."""
    out = {}
    for i in range(n):
        a = 2 * np.pi * ((i - k) % n) / n
        out[i] = (-float(np.sin(a)), 0.0, -float(np.cos(a)))
    return out


class TestIdentifyAnchored:
    """identify on symmetric robots: the host anchor and the pose pick the automorphism."""

    @SETTINGS
    @given(st.integers(4, 12), st.integers(0, 11), st.integers(0, 10**6))
    def test_ring_mapping_follows_the_anchor_not_the_ids(self, n, k, seed):
        """Host on any module's port 2 (all equivalent), any IDs and order: the module on the
        host cable is link0 and the roles run round the ring from it, as in the reference."""
        k %= n
        rot = rotated(n, k)
        physical = anchored(ring(n), (k, 2))
        other = relabelled(physical, seed)
        ren = {m: o for m, o in zip(physical.modules, _renaming(physical, other), strict=True)}
        result = identify(other, ring_entry(n))
        assert result.anchored is True and result.chosen_by == "anchor"
        assert result.mapping == {ren[rot[i]]: f"link{i}" for i in range(n)}

    def test_ring_anchor_port_off_the_reference_orbit_falls_back_to_the_anchor_module(self):
        """Port 4 is not equivalent to the reference's port 2 (ports are labels, a mirror is no
        automorphism): the module on the cable still gets position 0, flagged anchored=False."""
        result = identify(anchored(ring(8), (3, 4)), ring_entry(8))
        assert result.anchored is False
        assert result.mapping[3] == "link0" and result.mapping[4] == "link1"

    @pytest.mark.parametrize("seed", range(3))
    @pytest.mark.parametrize("host, other_host", [((8, 3), (9, 3)), ((2, 2), (6, 2))])
    def test_two_legged_ring_rehosted_on_the_equivalent_port_maps_the_same(self, host, other_host,
                                                                           seed):
        """Reference anchored on leg 8's end. Host on leg 9 (equivalent) maps onto it; host on a
        ring module (an orbit that cannot reach a leg) falls back to the anchor rule, and the
        equivalent host gives the same mapping relative to the physical modules."""
        base = ring_with_two_legs()
        swap = {**rotated(8, 4), 8: 9, 9: 8}  # the automorphism: half a turn, legs swapped
        cat = Catalog([CatalogEntry("legged", anchored(base, (8, 3)),
                                    {m: f"r{m}" for m in base.modules})])
        assert canonical_form(base).automorphisms == 2
        ref = identify(anchored(base, host), cat)
        assert ref.anchored is (host == (8, 3))
        physical = anchored(base, other_host)
        other = relabelled(physical, seed)
        ren = dict(zip(physical.modules, _renaming(physical, other), strict=True))
        got = identify(other, cat)
        assert got.mapping == {ren[swap[m]]: r for m, r in ref.mapping.items()}

    @pytest.mark.parametrize("k", range(8))
    def test_pose_picks_the_automorphism_when_the_ring_rests_on_another_module(self, k):
        """Anchor on module 0, but module k at the bottom: the roles follow the pose."""
        ref = anchored(ring(8), (0, 2))
        cat = Catalog([CatalogEntry("ring8", ref, {i: f"link{i}" for i in range(8)},
                                    down=ring_down(8))])
        result = identify(anchored(ring(8), (0, 2)), cat, down=ring_down(8, k))
        assert result.mapping == {(i + k) % 8: f"link{i}" for i in range(8)}
        assert result.chosen_by == ("anchor" if k == 0 else "pose")
        flat = {i: (0.0, 0.0, -1.0) for i in range(8)}  # the pose cannot tell: the anchor does
        tie = identify(anchored(ring(8), (k, 2)), cat, down=flat)
        assert tie.chosen_by == "anchor" and tie.mapping[k] == "link0"


class TestCanonicalForm:
    """canonical_form and automorphic_orders: the order, anchored first."""

    def test_automorphic_orders_one_per_automorphism_anchored_first(self):
        config = anchored(ring(6), (2, 2))
        orders = automorphic_orders(config)
        assert len(set(orders)) == 6 == canonical_form(config).automorphisms
        assert orders[0] == canonical_form(config).order and orders[0][0] == 2
        assert automorphic_orders(QUADRUPED) == [canonical_form(QUADRUPED).order]

    def test_equal_separate_robots_are_ordered_by_the_anchor_then_the_order_never_ids(self):
        """Two equal snakes in one scene: the one holding the anchor comes first in canonical
        order; without an anchor, the one listed first in the configuration's order."""
        pair = Configuration({1: "conro", 2: "conro", 3: "conro", 4: "conro"},
                             (Connection(2, 1, 1, 3), Connection(4, 1, 3, 3)), (1, 2, 3, 4))
        assert canonical_form(anchored(pair, (3, 2))).order[:2] == (3, 4)
        assert canonical_form(anchored(pair, (1, 2))).order[:2] == (1, 2)
        swapped = Configuration(pair.modules, pair.connections, (3, 4, 1, 2))
        assert canonical_form(swapped).order[:2] == (3, 4)
