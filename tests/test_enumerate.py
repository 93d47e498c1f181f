"""Enumeration of non-isomorphic Conro trees, checked against the Fuss-Catalan numbers."""

import json
from math import comb

import pytest

from conro_mj.configuration import BELLY_UP
from conro_mj.enumerate import (
    count_configurations,
    enumerate_configurations,
    extensions,
    random_tree,
    relabelled,
    ring,
    straight_buildable,
)
from conro_mj.geometry import find_overlap
from conro_mj.identification import canonical_form, canonical_key


def fuss_catalan(n: int) -> int:
    """Ternary trees with n nodes: each module has three passive child slots."""
    return comb(3 * n, n) // (2 * n + 1)


def test_counts_match_fuss_catalan_up_to_7():
    e = enumerate_configurations(7)  # about 0.6 s here (timing: scripts, not tests)
    assert e.counts == {n: fuss_catalan(n) for n in range(1, 8)}
    assert [e.counts[n] for n in range(1, 8)] == [1, 3, 12, 55, 273, 1428, 7752]


def test_orientations_double_each_dock():
    """Trees have no automorphisms, so each of the N-1 docks' two orientations is new."""
    e = enumerate_configurations(5, orientations=True)
    assert e.counts == {n: fuss_catalan(n) * 2 ** (n - 1) for n in range(1, 6)}
    ups = [cfg for cfg in e.configurations[2] if cfg.connections[0].orientation == BELLY_UP]
    assert len(ups) == 3


def test_levels_are_distinct_trees():
    e = enumerate_configurations(5)
    for n, level in e.configurations.items():
        keys = [canonical_key(c) for c in level]
        assert len(set(keys)) == len(keys)
        for c in level:
            assert len(c.modules) == n and len(c.connections) == n - 1
            assert canonical_form(c).key.split("|")[-1].startswith("T")
        if n > 1:
            for parents in e.parents[n]:
                assert parents and all(0 <= j < e.counts[n - 1] for j in parents)


def test_extensions_fill_every_free_passive_port():
    single = enumerate_configurations(1).configurations[1][0]
    assert len(extensions(single)) == 3
    assert len(extensions(single, orientations=True)) == 6
    snake3 = enumerate_configurations(3).configurations[3][0]
    assert len(extensions(snake3)) == 2 * 3 + 1


def test_progress_callback():
    seen = []
    enumerate_configurations(4, progress=lambda stage, done, total: seen.append(
        (stage, done, total)))
    finals = [s for s in seen if s[1] == s[2]]
    assert [s[0] for s in finals] == [f"enumerate {n} modules" for n in (2, 3, 4)]


def test_straight_buildable_with_a_given_overlap_function():
    """Counting logic, with a stand-in rule: 'overlap' when a module uses both side ports."""
    def sides(config):
        ports = config.ports()
        for m, p in ports.items():
            if p[1] is not None and p[3] is not None:
                return (m, m)
        return None

    e = enumerate_configurations(5)
    counts = straight_buildable(e, overlap=sides)
    expected = {n: sum(1 for c in level if sides(c) is None)
                for n, level in e.configurations.items()}
    assert counts == expected


def test_count_configurations_plain_data():
    data = count_configurations(4, buildable=False)
    assert data == {"counts": {"1": 1, "2": 3, "3": 12, "4": 55}, "straight_buildable": None}
    assert json.loads(json.dumps(data)) == data
    data = count_configurations(3, overlap=lambda c: None)
    assert data["straight_buildable"] == {"1": 1, "2": 3, "3": 12}


def test_straight_buildable_matches_geometry_find_overlap():
    """The incremental default agrees with geometry.find_overlap on every tree of <= 4 modules
    and counts the real numbers."""
    e = enumerate_configurations(5)
    small = enumerate_configurations(4)
    assert straight_buildable(small) == straight_buildable(small, overlap=find_overlap)
    counts = straight_buildable(e)
    # found: 1, 3, 12, 55, 261 (in 12 of the 273 five-module trees two modules overlap);
    # 1274 of 1428 at 6 modules, 6296 of 7752 at 7.
    assert counts == {1: 1, 2: 3, 3: 12, 4: 55, 5: 261}
    overlapping = [c for c in e.configurations[5] if find_overlap(c) is not None]
    assert len(overlapping) == 273 - 261


def test_generators():
    t = random_tree(30, 1)
    assert len(t.modules) == 30 and len(t.connections) == 29
    assert canonical_key(relabelled(t, 3)) == canonical_key(t)
    assert len(ring(5).connections) == 5
    with pytest.raises(ValueError, match="at least 2"):
        ring(1)
    with pytest.raises(ValueError, match="at least 1"):
        enumerate_configurations(0)
