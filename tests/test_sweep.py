"""A tiny sweep: 2 robots x 2 period scales, 1 s each, 2 workers; same seed, same table."""

import argparse
import csv
import json

import pytest

from conro_mj import sweep as sw

ROBOTS = ["snake6", "hexapod"]
GRID = {"period_scale": [0.9, 1.1]}


def test_tiny_sweep_table_and_determinism(tmp_path):
    spec = {"robots": ROBOTS, "seconds": 1, "settle_s": 0.2, "seed": 3, "grid": GRID}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    tables = []
    for k in range(2):
        out = tmp_path / f"r{k}.csv"
        args = argparse.Namespace(spec=str(tmp_path / "spec.json"), out=str(out), workers=2,
                                  seed=None, json=False)
        assert sw.main_sweep(args) == 0
        with out.open() as f:
            reader = csv.DictReader(f)
            assert tuple(reader.fieldnames) == sw.COLUMNS
            tables.append(list(reader))
    rows = tables[0]
    assert [(r["robot"], float(r["period_scale"])) for r in rows] == [
        (r, p) for r in ROBOTS for p in GRID["period_scale"]]
    for r in rows:
        assert float(r["seconds"]) == pytest.approx(1.0)
        assert r["seed"] == "3"
        for c in ("distance_m", "speed_mps", "mean_power_w", "cost_of_transport"):
            float(r[c])
    assert tables[0] == tables[1]


def test_seed_changes_start_and_grid_is_checked():
    a = sw.sweep(["snake6"], {}, 0.2, workers=1, seed=1, settle_s=0.1, progress=False)
    b = sw.sweep(["snake6"], {}, 0.2, workers=1, seed=2, settle_s=0.1, progress=False)
    assert a[0]["distance_m"] != b[0]["distance_m"]
    with pytest.raises(ValueError):
        sw.check_spec({"robots": ["snake6"], "grid": {"speed": [1]}})
