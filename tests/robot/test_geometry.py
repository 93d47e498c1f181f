"""Oriented-box penetration (the separating-axis test the overlap checks use)."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from conro_mj.robot.geometry import Box, box_penetration


def rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random proper rotation."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def box(rng, spread=0.1, turn=True) -> Box:
    return Box(rng.uniform(-spread, spread, 3), rotation(rng) if turn else np.eye(3),
               rng.uniform(0.01, 0.05, 3))


seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seeds)
def test_aligned_boxes_overlap_by_the_least_axis_overlap(seed):
    rng = np.random.default_rng(seed)
    a, b = box(rng, turn=False), box(rng, turn=False)
    expected = min(a.half + b.half - np.abs(b.center - a.center))
    assert math.isclose(box_penetration(a, b), expected, abs_tol=1e-12)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seeds)
def test_penetration_is_symmetric_and_moves_with_the_pair(seed):
    rng = np.random.default_rng(seed)
    a, b = box(rng), box(rng)
    depth = box_penetration(a, b)
    assert math.isclose(depth, box_penetration(b, a), abs_tol=1e-12)
    r, t = rotation(rng), rng.uniform(-1, 1, 3)
    moved = [Box(r @ x.center + t, r @ x.rotation, x.half) for x in (a, b)]
    assert math.isclose(depth, box_penetration(*moved), abs_tol=1e-9)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seeds)
def test_a_corner_inside_overlaps_and_far_spheres_do_not(seed):
    rng = np.random.default_rng(seed)
    a, b = box(rng), box(rng)
    corners = b.center + (np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1)
                                    for z in (-1, 1)]) * b.half) @ b.rotation.T
    local = (corners - a.center) @ a.rotation  # corners in a's frame
    if np.any(np.all(np.abs(local) < a.half, axis=1)):
        assert box_penetration(a, b) > 0
    gap = np.linalg.norm(b.center - a.center)
    if gap > np.linalg.norm(a.half) + np.linalg.norm(b.half):
        assert box_penetration(a, b) <= 0


def deepest_common_point(a: Box, b: Box) -> float:
    """Largest s such that a point lies at least s inside both boxes' slabs (a linear
    program, independent of the separating axes): > 0 exactly when the boxes overlap."""
    rows, bounds = [], []
    for x in (a, b):
        for sign in (1, -1):
            for k in range(3):  # sign * axis_k . (p - c) + s <= half_k
                rows.append([*(sign * x.rotation[:, k]), 1.0])
                bounds.append(x.half[k] + sign * x.rotation[:, k] @ x.center)
    res = linprog([0, 0, 0, -1], A_ub=rows, b_ub=bounds, bounds=[(None, None)] * 3 + [(None, 1)])
    return -res.fun


@settings(max_examples=300, deadline=None, derandomize=True)
@given(seeds)
def test_overlap_agrees_with_a_linear_program(seed):
    """Edge-to-edge cases included: the nine cross-product axes are what separate them."""
    rng = np.random.default_rng(seed)
    a, b = box(rng, spread=0.06), box(rng, spread=0.06)
    depth, common = box_penetration(a, b), deepest_common_point(a, b)
    if abs(depth) > 1e-6 and abs(common) > 1e-6:
        assert (depth > 0) == (common > 0)
