"""Enumeration of non-isomorphic Conro trees, checked against the Fuss-Catalan numbers, and
enumerated trees built as assemblies."""

import json
from math import comb

import numpy as np
import pytest

from conro_mj.robot.configuration import BELLY_UP, Configuration, Connection
from conro_mj.robot.geometry import find_overlap, module_boxes, module_poses
from conro_mj.topology.enumerate import (
    count_configurations,
    enumerate_configurations,
    extensions,
    from_configuration,
    random_tree,
    relabelled,
    ring,
    straight_buildable,
)
from conro_mj.topology.identification import canonical_form, canonical_key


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


SAMPLES = np.stack(np.meshgrid(*[np.linspace(-1, 1, k) for k in (5, 3, 3)], indexing="ij"),
                   -1).reshape(-1, 3)  # 45 points spread over a box, corners included
SHRINK = 0.001  # m: docked faces touch; only points 1 mm inside a box count


def sampled_overlap(config) -> bool:
    """An overlap test independent of the package's: points sampled inside each segment box
    of one module, tested against every box of every other module (no separating-axis test,
    no reuse of a parent's verdict). Only the straight-joint poses come from geometry."""
    poses, _ = module_poses(config)
    ids = sorted(poses)
    boxes = {m: list(module_boxes(poses[m]).values()) for m in ids}
    points = {m: np.vstack([b.center + (SAMPLES * (b.half - SHRINK)) @ b.rotation.T
                            for b in boxes[m]]) for m in ids}
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            if np.linalg.norm(poses[a][:3, 3] - poses[b][:3, 3]) > 0.12:
                continue  # modules are 108 mm long: centres further apart cannot overlap
            for x, y in ((a, b), (b, a)):
                for box in boxes[y]:
                    local = (points[x] - box.center) @ box.rotation
                    if np.all(np.abs(local) < box.half - SHRINK, axis=1).any():
                        return True
    return False


def test_straight_buildable_agrees_with_an_independent_brute_force_at_6_modules():
    """The incremental count (only the newest module's pairs tested, a parent's overlap
    inherited) against a brute force over every configuration of <= 6 modules with
    sampled_overlap: 1, 3, 12, 55, 261, 1274, the docs' row (docs/stages.md), derived twice."""
    e = enumerate_configurations(6)
    brute = {n: sum(not sampled_overlap(c) for c in level)
             for n, level in e.configurations.items()}
    assert brute == {1: 1, 2: 3, 3: 12, 4: 55, 5: 261, 6: 1274}
    assert straight_buildable(e) == brute


def test_find_overlap_agrees_with_the_brute_force_where_something_overlaps():
    """At 5 modules, the first size where modules can overlap (12 of 273): geometry's
    find_overlap (used by assembly validation) flags exactly the brute force's overlapping
    configurations, checked on those 12 and on 30 of the others."""
    level = enumerate_configurations(5).configurations[5]
    flags = [sampled_overlap(c) for c in level]
    bad = [c for c, f in zip(level, flags, strict=True) if f]
    good = [c for c, f in zip(level, flags, strict=True) if not f][::8]
    assert len(bad) == 12 and len(good) >= 30
    assert all(find_overlap(c) is not None for c in bad)
    assert all(find_overlap(c) is None for c in good)


def test_generators():
    t = random_tree(30, 1)
    assert len(t.modules) == 30 and len(t.connections) == 29
    assert canonical_key(relabelled(t, 3)) == canonical_key(t)
    assert len(ring(5).connections) == 5
    with pytest.raises(ValueError, match="at least 2"):
        ring(1)
    with pytest.raises(ValueError, match="at least 1"):
        enumerate_configurations(0)


def test_from_configuration_builds_every_four_module_tree_with_a_host():
    trees = enumerate_configurations(4).configurations[4]
    for config in trees:
        a = from_configuration(config)
        assert a.host is not None and 0 not in a.ids
        assert canonical_key(a.configuration()) == canonical_key(config)


def test_from_configuration_refuses_a_non_dock_link():
    config = Configuration({1: "conro", 2: "conro"}, (Connection(1, 2, 2, 4),))
    with pytest.raises(ValueError, match="not a dock"):
        from_configuration(config)
