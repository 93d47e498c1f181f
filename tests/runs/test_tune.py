"""CMA-ES tuning: the wave vector round trip, scores over perturbed starts, a seeded search
that improves, and the same result with 1 and 2 workers."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from conro_mj.control import catalog as cat
from conro_mj.errors import InputError
from conro_mj.physics.validity import Validity
from conro_mj.runs import tune

CATALOG = cat.load_catalog()


def test_wave_vector_round_trip_keeps_every_wave_in_range():
    raw = cat.gait_to_json(cat.find(CATALOG, "quadruped").gait)
    x, slots, lo, hi = tune.wave_vector(raw)
    assert len(x) == 1 + 6 * 2 * 3 and np.all(lo <= x) and np.all(x <= hi)
    assert tune.waves_from_vector(raw, x, slots) == raw
    wild = tune.waves_from_vector(raw, hi, slots)  # every offset and amplitude at +90
    parsed = cat.parse_gait(wild, set(cat.find(CATALOG, "quadruped").roles.values()), "x")
    assert all(abs(w.offset) + abs(w.amplitude) <= np.pi / 2 + 1e-9
               for waves in parsed.roles.values() for w in waves.values())


def test_run_score_penalises_tipping_and_straying():
    base = {"distance_m": 1.0, "displacement_m": 1.0, "heading_error_deg": 0.0,
            "max_lateral_m": 0.0, "max_tilt_deg": 10.0, "tipped": False,
            **Validity().to_json()}
    assert tune.run_score(base) == 1.0
    assert tune.run_score(base | {"tipped": True}) == 1.0 - tune.TIP_PENALTY_M
    assert tune.run_score(base | {"heading_error_deg": 40.0}) < 1.0
    assert tune.run_score({"diverged": "nan"}) == tune.DIVERGED_SCORE
    # a spread over the starts costs: same mean, one spread out
    assert tune.robust_score([base, base]) > tune.robust_score(
        [base | {"distance_m": 0.5}, base | {"distance_m": 1.5}])


def test_the_displacement_objective_scores_any_direction_and_still_penalises_tipping():
    sideways = {"distance_m": 0.1, "displacement_m": 1.0, "heading_error_deg": 84.0,
                "max_lateral_m": 1.0, "max_tilt_deg": 10.0, "tipped": False,
                **Validity().to_json()}
    assert tune.run_score(sideways, "displacement") == 1.0
    assert tune.run_score(sideways) < 0.1  # the heading objective: along it, straying costs
    tipped = sideways | {"tipped": True, "max_tilt_deg": 90.0}
    assert tune.run_score(tipped, "displacement") < 1.0 - tune.TIP_PENALTY_M
    with pytest.raises(InputError, match="objective"):
        tune.run_score(sideways, "speed")


TUNED_SNAKE6 = Path(__file__).resolve().parents[1] / "data" / "snake6_tuned_gait.json"


def weak_snake_target():
    """snake6 with the amplitudes of its former (CMA-ES tuned, until 2026-12-24) catalog gait
    halved: room to improve. (Its catalog gait is now the synthesized pitch wave.)"""
    spec = cat.find(CATALOG, "snake6")
    target = tune.target_for(spec.assembly, CATALOG, "snake6")
    weak = json.loads(TUNED_SNAKE6.read_text())
    for joints in weak["roles"].values():
        for w in joints.values():
            w["amplitude_deg"] = round(w["amplitude_deg"] / 2, 3)
    return dataclasses.replace(target, gait=weak)


def test_target_of_a_catalog_robot_is_found_through_discovery():
    target = tune.target_for(cat.find(CATALOG, "snake6").assembly, CATALOG, "x")
    assert target.kind == "catalog" and target.name == "snake6"
    assert sorted(target.mapping.values()) == sorted(cat.find(CATALOG, "snake6").roles.values())


def test_a_seeded_search_improves_and_is_the_same_with_1_and_2_workers():
    """Measured (mujoco 4.1.0 and 4.2.0, numpy 2.4.6): the weakened snake6 scores 0.073 m at
    the start and 0.112 m after 13 candidates (x1.54). A tuner that hands back its start
    fails here; whether CMA-ES learns is tested on known optima (test_search.py: 13 samples
    about this start beat it by 1.3x even unguided)."""
    target = weak_snake_target()
    runs = [tune.tune(target, evals=13, seconds=2.0, seeds=2, seed=4, popsize=6, workers=w)
            for w in (2, 1)]
    best = runs[0]
    assert best.evaluations == 13 and len(best.history) == 3
    assert best.score >= 1.3 * best.start_score > 0
    assert runs[1].score == best.score and runs[1].gait == best.gait


def test_a_search_scores_by_its_objective():
    best = tune.tune(weak_snake_target(), evals=3, seconds=1.0, seeds=1, seed=1, workers=0,
                     objective="displacement")
    assert best.objective == "displacement"
    (run,) = best.runs  # one start: no spread; upright and level, so no penalties
    assert not run["tipped"] and run["max_tilt_deg"] < tune.TILT_MARGIN_DEG
    assert best.score == run["displacement_m"] != run["distance_m"]


@pytest.mark.parametrize("kw", [{"evals": 0}, {"seeds": 0}, {"seconds": float("nan")},
                                {"objective": "speed"}])
def test_bad_budgets_are_refused(kw):
    with pytest.raises(InputError):
        tune.tune(weak_snake_target(), **({"evals": 2, "seconds": 1.0, "seeds": 1} | kw))


def test_a_run_that_is_not_physical_scores_as_failed():
    base = {"distance_m": 1.0, "displacement_m": 1.0, "heading_error_deg": 0.0,
            "max_lateral_m": 0.0, "max_tilt_deg": 10.0, "tipped": False,
            **Validity().to_json()}
    assert tune.run_score(base) == 1.0
    sunk = base | Validity(max_floor_penetration_mm=2.0).to_json()
    assert tune.run_score(sunk) == tune.DIVERGED_SCORE
    assert tune.run_score(sunk, "displacement") == tune.DIVERGED_SCORE


def test_a_legged_run_that_does_not_carry_its_body_scores_less():
    carried = {"distance_m": 1.0, "displacement_m": 1.0, "heading_error_deg": 0.0,
               "max_lateral_m": 0.0, "max_tilt_deg": 10.0, "tipped": False,
               **Validity().to_json(), "clearance": 0.95, "min_lift_mm": 12.0,
               "height_range_mm": 10.0}
    assert tune.run_score(carried) == 1.0
    dragged = carried | {"clearance": 0.45}  # half the clearance target short
    assert tune.run_score(dragged) == pytest.approx(1.0 / (1.0 + tune.CARRY_WEIGHT * 0.5))
    bounding = carried | {"height_range_mm": 30.0}
    assert tune.run_score(bounding) < tune.run_score(carried | {"height_range_mm": 20.0}) < 1.0
    assert tune.run_score(carried | {"min_lift_mm": 5.0}) < 1.0
