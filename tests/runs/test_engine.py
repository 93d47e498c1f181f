"""The Ray engine: results in task order, failures as values, the same with 1 or 2 workers."""

import pytest

from conro_mj.errors import InputError
from conro_mj.runs import engine


def square_or_fail(x):
    if x == 3:
        raise ValueError("three is refused\nsecond line")
    return x * x


@pytest.mark.parametrize("workers", [0, 1, 2])
def test_results_in_task_order_and_a_failure_is_a_value(workers):
    out = engine.map_tasks(square_or_fail, list(range(6)), workers=workers)
    assert out[:3] == [0, 1, 4] and out[4:] == [16, 25]
    err = out[3]
    assert isinstance(err, engine.TaskError)
    assert str(err) == "ValueError: three is refused"
    assert "square_or_fail" in err.traceback


def test_a_negative_number_of_workers_is_refused():
    with pytest.raises(InputError, match="workers"):
        engine.map_tasks(square_or_fail, [1], workers=-1)


def test_no_tasks_gives_no_results():
    assert engine.map_tasks(square_or_fail, []) == []


def test_the_engine_reports_where_it_runs():
    info = engine.start()
    assert info.address is None and info.cpus >= 1 and info.startup_s >= 0
