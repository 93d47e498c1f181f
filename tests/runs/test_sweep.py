"""A tiny sweep on Ray: 2 robots x 2 period scales, 1 s each; same table with 1 and 2 workers."""

import csv
import json

import pytest

from conro_mj import cli
from conro_mj.runs import sweep as sw

ROBOTS = ["snake6", "hexapod"]
GRID = {"period_scale": [0.9, 1.1]}


def test_tiny_sweep_table_and_determinism(tmp_path):
    spec = {"robots": ROBOTS, "seconds": 1, "settle_s": 0.2, "seed": 3, "grid": GRID}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    tables = []
    for k, workers in enumerate((2, 1)):  # same table whatever the number of workers
        out = tmp_path / f"r{k}.csv"
        assert cli.main(["sweep", str(tmp_path / "spec.json"), "--out", str(out),
                         "--workers", str(workers)]) == 0
        with out.open() as f:
            reader = csv.DictReader(f)
            assert tuple(reader.fieldnames) == sw.COLUMNS
            tables.append(list(reader))
    rows = tables[0]
    assert [(r["robot"], float(r["period_scale"])) for r in rows] == [
        (r, p) for r in ROBOTS for p in GRID["period_scale"]]
    for r in rows:
        assert r["identified"] == r["robot"] and r["gait_source"] == "catalog"
        assert r["error"] == ""
        assert float(r["seconds"]) == pytest.approx(1.0)
        assert r["seed"] == "3"
        assert float(r["mean_power_w"]) > 0
        assert float(r["distance_m"]) == pytest.approx(float(r["speed_mps"]) * 1.0, rel=1e-6)
    assert tables[0] == tables[1]


def test_run_spec_gives_the_rows_and_the_seed_option_overrides_the_spec(tmp_path):
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"robots": ["snake6"], "seconds": 0.2, "settle_s": 0.1,
                                "seed": 1}))
    rows = sw.run_spec(spec, workers=1)
    assert [r["seed"] for r in rows] == [1]
    assert sw.run_spec(spec, seed=2, workers=1)[0]["seed"] == 2


def test_seed_changes_start_and_grid_is_checked():
    a = sw.sweep(["snake6"], {}, 0.2, workers=1, seed=1, settle_s=0.1, progress=False)
    b = sw.sweep(["snake6"], {}, 0.2, workers=1, seed=2, settle_s=0.1, progress=False)
    assert a[0]["distance_m"] != b[0]["distance_m"]
    with pytest.raises(ValueError):
        sw.check_spec({"robots": ["snake6"], "grid": {"speed": [1]}})


@pytest.mark.parametrize("spec, fragment", [
    ({"robots": ["snake6"], "grid": [1, 2]}, "'grid' must be an object"),
    ({"robots": ["snake6"], "seed": 1.5}, "'seed' must be a non-negative integer"),
    ({"robots": ["snake6"], "seconds": float("inf")}, "'seconds' must be a positive finite"),
    ({"robots": ["snake6"], "settle_s": -1}, "'settle_s' must be a positive finite"),
    ({"robots": []}, "non-empty list 'robots'"),
    ({"robots": [5]}, r"robots\[0\] must be a robot name"),
    ({"robots": ["snake6"], "seconds": 1e9}, "'seconds' must be at most 3600"),
])
def test_bad_specs_are_refused(spec, fragment):
    with pytest.raises(ValueError, match=fragment):
        sw.check_spec(spec)


def test_unknown_robot_fails_before_any_run():
    with pytest.raises(ValueError, match="sweep robot 'octopus' is neither"):
        sw.sweep(["octopus"], {}, 0.2, workers=2, progress=False)


def test_a_shape_the_catalog_does_not_know_walks_a_synthesized_gait(tmp_path):
    from conro_mj.robot import shapes

    five = tmp_path / "snake5.json"
    shapes.snake(5).save(five)
    rows = sw.sweep(["snake8", str(five)], {}, 0.5, workers=2, seed=0, settle_s=0.2,
                    progress=False)
    assert [(r["identified"], r["gait_source"]) for r in rows] == [
        ("snake8", "catalog"), (None, "synthesized")]
    assert all(r["error"] == "" for r in rows)


def test_a_failed_run_is_a_row_with_its_error(tmp_path):
    from conro_mj.robot import shapes

    plan = tmp_path / "no_host.json"
    shapes.snake(3, host=None).save(plan)  # nothing can be discovered without a host cable
    rows = sw.sweep(["snake6", str(plan)], {}, 0.3, workers=2, seed=0, settle_s=0.1,
                    progress=False)
    assert rows[0]["error"] == "" and rows[0]["identified"] == "snake6"
    assert rows[1]["robot"] == str(plan) and "no host cable" in rows[1]["error"]
    assert rows[1]["distance_m"] == ""


def _row(robot, p, a, f, d, tipped=False, physical=True, error=""):
    return {"robot": robot, "period_scale": p, "amplitude_scale": a, "friction": f,
            "distance_m": d if not error else "", "tipped": tipped, "physical": physical,
            "error": error}


def test_the_sweep_plot_draws_a_panel_per_robot_and_counts_failures(tmp_path):
    from conro_mj.errors import InputError
    from conro_mj.runs.plots import sweep_figure

    rows = [_row(r, p, a, 0.3, 0.1 * p * a) for r in ("a", "b") for p in (0.8, 1.2)
            for a in (1.0, 1.5)] + [_row("b", 1.0, 1.0, 0.3, 0.0, tipped=True),
                                     _row("c", 1.0, 1.0, 0.3, 0, error="no host cable")]
    png = sweep_figure(rows, tmp_path / "s.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
    svg = sweep_figure(rows, tmp_path / "s.svg").read_text()
    assert "9 runs, 1 failed" in svg  # matplotlib keeps each text as a comment
    with pytest.raises(InputError):
        sweep_figure([], tmp_path / "e.png")
    with pytest.raises(InputError):
        sweep_figure(rows, tmp_path / "s.jpg")
    assert not (tmp_path / "e.png").exists() and not (tmp_path / "s.jpg").exists()


def test_sweep_plot_option_writes_the_figure_and_refuses_a_bad_name_first(tmp_path, capsys):
    spec = {"robots": ["snake6"], "seconds": 0.3, "settle_s": 0.1, "seed": 0,
            "grid": {"period_scale": [0.9, 1.1]}}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    out, png = tmp_path / "r.csv", tmp_path / "r.png"
    assert cli.main(["sweep", str(tmp_path / "spec.json"), "--out", str(out), "--plot",
                     str(png), "--workers", "1"]) == 0
    assert f"plot: {png}" in capsys.readouterr().out and png.stat().st_size > 1000
    bad = tmp_path / "r2.csv"
    assert cli.main(["sweep", str(tmp_path / "spec.json"), "--out", str(bad), "--plot",
                     str(tmp_path / "r.gif")]) == 2
    assert "--plot" in capsys.readouterr().err and not bad.exists()
    same = tmp_path / "same.png"
    assert cli.main(["sweep", str(tmp_path / "spec.json"), "--out", str(same), "--plot",
                     str(same)]) == 2
    assert "the same file" in capsys.readouterr().err and not same.exists()
