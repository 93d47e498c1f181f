"""The CMA-ES search on objectives whose optimum is known, and against random search at the
same budget: the expectations come from the objectives, not from the search."""

import numpy as np
import pytest

from conro_mj.runs.tune import search


def _batch(f):
    """A scorer for `search`: each candidate's score, the candidate itself as payload."""
    return lambda us: [(float(f(u)), u.copy()) for u in us]


@pytest.mark.parametrize("optimum", [(0.7, 0.2, 0.55, 0.9), (1.0, 0.0, 0.3, 0.5)])
def test_it_finds_the_peak_of_a_bowl_inside_the_cube_and_on_its_faces(optimum):
    peak = np.array(optimum)
    found = search(_batch(lambda u: -np.sum((u - peak) ** 2)), np.full(4, 0.5), 0.15, 300)
    assert found.evaluations == 300
    assert np.max(np.abs(found.payload - peak)) < 0.02
    assert found.score == pytest.approx(-np.sum((found.payload - peak) ** 2))
    assert found.start_score == pytest.approx(-np.sum((0.5 - peak) ** 2))
    assert np.all(np.diff(found.history) >= 0)


def _valley(u):
    """A narrow curved valley (Rosenbrock in [0, 1]^6, optimum 0 at u = 0.75)."""
    x = 4.0 * u - 2.0
    return -np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2)


def test_it_beats_random_search_at_the_same_budget():
    budget, wins = 400, 0
    for seed in range(5):
        cma_best = search(_batch(_valley), np.full(6, 0.2), 0.2, budget, seed=seed).score
        rng = np.random.default_rng(seed)
        random_best = max(_valley(u) for u in rng.random((budget, 6)))
        wins += cma_best > 2.0 * random_best  # both negative: within half random's loss
    assert wins == 5


def test_the_start_is_candidate_one_and_the_budget_is_kept():
    seen = []

    def scored(us):
        seen.extend(u.copy() for u in us)
        return [(-float(np.sum(u)), None) for u in us]

    found = search(scored, np.array([0.3, 0.4]), 0.1, 17, popsize=6)
    assert len(seen) == 17 and found.evaluations == 17
    assert np.array_equal(seen[0], [0.3, 0.4])
    assert len(found.history) == 1 + 3  # the start, then generations of 6, 6 and 4
    assert all(np.all((u >= 0) & (u <= 1)) for u in seen)


def test_the_same_seed_gives_the_same_search():
    f = _batch(_valley)
    a, b = (search(f, np.full(6, 0.2), 0.2, 60, seed=3) for _ in range(2))
    assert a.score == b.score and np.array_equal(a.payload, b.payload)
    assert search(f, np.full(6, 0.2), 0.2, 60, seed=4).score != a.score
