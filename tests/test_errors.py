"""One exception root for bad input: only InputError becomes `error: ...` and exit 2; a bug
shows its traceback (exit 1); Ctrl-C exits 130 with the recording closed and valid."""

import json
import subprocess
import sys

import pytest
from rerun.chunk import RrdReader

from conro_mj import cli
from conro_mj.control import merge_dock
from conro_mj.control.catalog import CatalogError
from conro_mj.errors import InputError
from conro_mj.physics.latches import LatchError
from conro_mj.physics.sim import PhysicsDiverged
from conro_mj.robot import shapes
from conro_mj.robot.assembly import AssemblyError, load_assembly
from conro_mj.runs import merge, pipeline, reconfigure, record
from conro_mj.runs.scenario import ScenarioError
from conro_mj.runs.sweep import SpecError, load_spec

# The package's exceptions that are not bad input: a diverged simulation exits 4; a guided
# dock's stop signal never leaves the dock (GuidedDock.run turns it into the event's reason),
# nor does a merge dock's latch signal (merge_dock turns it into its result).
NOT_INPUT = {PhysicsDiverged, reconfigure._DockAborted, merge_dock.Latched, merge._RunEnded}


def package_exceptions() -> set[type]:
    """Every exception class defined in a module of conro_mj."""
    import importlib
    import pkgutil

    import conro_mj

    found = set()
    for info in pkgutil.walk_packages(conro_mj.__path__, "conro_mj."):
        module = importlib.import_module(info.name)
        found |= {obj for obj in vars(module).values() if isinstance(obj, type)
                  and issubclass(obj, BaseException) and obj.__module__ == module.__name__}
    return found


def test_every_input_error_type_derives_from_the_one_root():
    for cls in (AssemblyError, CatalogError, SpecError, ScenarioError, LatchError,
                cli.UsageError):
        assert issubclass(cls, InputError) and issubclass(cls, ValueError)


def test_every_exception_of_the_package_is_an_input_error_or_named_apart():
    found = package_exceptions()
    assert {AssemblyError, CatalogError, SpecError, ScenarioError, LatchError,
            cli.UsageError, InputError} <= found
    assert {cls for cls in found - NOT_INPUT if not issubclass(cls, InputError)} == set()


def test_the_roots_docstring_names_every_kind_of_input_error():
    from conro_mj import errors

    kinds = {cls for cls in package_exceptions() if issubclass(cls, InputError)} - {InputError}
    assert {cls.__name__ for cls in kinds if cls.__name__ not in errors.__doc__} == set()


@pytest.mark.parametrize("error", [AssemblyError, CatalogError, SpecError, ScenarioError,
                                   LatchError, cli.UsageError])
def test_main_turns_each_input_error_into_one_line_and_exit_2(error, monkeypatch, capsys):
    def refuse(*a, **k):
        raise error("a refused input")

    monkeypatch.setattr(pipeline, "discover", refuse)
    assert cli.main(["discover", "snake6"]) == cli.EXIT_BAD_INPUT
    assert capsys.readouterr().err == "error: a refused input\n"


def test_a_bug_inside_the_package_is_not_reported_as_bad_input(monkeypatch, capsys):
    def broken(*a, **k):
        raise ValueError("an internal bug")

    monkeypatch.setattr(pipeline, "discover", broken)
    with pytest.raises(ValueError, match="an internal bug"):  # traceback, not exit 2
        cli.main(["discover", "snake6"])
    assert "error:" not in capsys.readouterr().err


def test_a_bug_gives_a_traceback_and_exit_1_from_the_command_line(tmp_path):
    code = ("import sys; from conro_mj import cli; from conro_mj.runs import pipeline\n"
            "def broken(*a, **k): raise ValueError('an internal bug')\n"
            "pipeline.discover = broken\n"
            "sys.exit(cli.main(['discover', 'snake6']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 1
    assert "Traceback" in r.stderr and "ValueError: an internal bug" in r.stderr


def test_ctrl_c_exits_130_and_the_recording_stays_valid(tmp_path, monkeypatch, capsys):
    calls = {"n": 0}
    original = record.Recorder.on_control

    def interrupted(self, sim, t, targets, links):
        calls["n"] += 1
        if calls["n"] > 20:
            raise KeyboardInterrupt
        original(self, sim, t, targets, links)

    monkeypatch.setattr(record.Recorder, "on_control", interrupted)
    rrd = tmp_path / "run.rrd"
    assert cli.main(["walk", "snake6", "--seconds", "5", "--record", str(rrd)]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err
    assert len(RrdReader(rrd).recordings()) == 1  # closed: readable, with its one recording


@pytest.mark.parametrize("text", ["", "  \n"])
def test_an_empty_file_is_called_empty(tmp_path, text, capsys):
    f = tmp_path / "empty.json"
    f.write_text(text)
    with pytest.raises(AssemblyError, match=r"empty\.json is empty$"):
        load_assembly(f)
    with pytest.raises(SpecError, match="is empty"):
        load_spec(f)
    assert cli.main(["identify", str(f)]) == 2
    assert capsys.readouterr().err.strip() == f"error: {f} is empty"


def test_binary_and_deeply_nested_files_are_input_errors(tmp_path):
    b = tmp_path / "b.json"
    b.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(AssemblyError, match="not UTF-8"):
        load_assembly(b)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(AssemblyError, match="nested too deeply"):
        load_assembly(deep)
    big = tmp_path / "big.json"
    big.write_text('{"modules": [{"id": ' + "9" * 5000 + "}]}")
    with pytest.raises(AssemblyError, match=r"an integer of more than \d+ digits\)$"):
        load_assembly(big)


def test_a_byte_order_mark_is_allowed(tmp_path):
    """Editors on some systems write UTF-8 with a BOM: the file reads as without one."""
    f = tmp_path / "bom.json"
    shapes.quadruped().save(f)
    f.write_bytes(b"\xef\xbb\xbf" + f.read_bytes())
    assert load_assembly(f) == shapes.quadruped()


def test_identify_reports_every_file_and_exits_2_at_the_end(tmp_path, capsys):
    a, bad, c = tmp_path / "a.json", tmp_path / "bad.json", tmp_path / "c.json"
    shapes.quadruped().save(a)
    bad.write_text("{not json")
    shapes.snake(6).save(c)
    assert cli.main(["identify", str(a), str(bad), str(c)]) == 2
    out = capsys.readouterr()
    assert [line.split(":")[0] for line in out.out.splitlines()] == [str(a), str(c)]
    assert out.err.strip().splitlines() == [
        f"error: {bad}: not valid JSON (Expecting property name enclosed in double quotes "
        "at line 1)"]
    assert cli.main(["identify", str(a), str(bad), str(c), "--json"]) == 2
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [r["file"] for r in rows] == [str(a), str(bad), str(c)]
    assert rows[0]["match"] == "quadruped" and rows[2]["match"] == "snake6"
    assert "not valid JSON" in rows[1]["error"] and "match" not in rows[1]


def test_a_real_ctrl_c_from_the_shell(tmp_path):
    """SIGINT to a running `walk`: exit 130, one line, the recording readable."""
    import signal
    import time

    rrd = tmp_path / "run.rrd"
    def default_sigint():  # a shell's background job may ignore SIGINT; the child must not
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    p = subprocess.Popen([sys.executable, "-m", "conro_mj.cli", "walk", "snake6",
                          "--seconds", "3600", "--record", str(rrd)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=default_sigint)
    try:
        # the recording is staged in a hidden file beside run.rrd until it closes
        # (paths.Staged: ".run.rrd.<random>"); waiting for run.rrd itself waited for the end
        # of the walk on a fast machine
        deadline = time.monotonic() + 90
        while (not list(tmp_path.glob(".run.rrd.*")) and time.monotonic() < deadline
               and p.poll() is None):
            time.sleep(0.1)
        assert list(tmp_path.glob(".run.rrd.*")), "the recording was never started"
        time.sleep(1.0)  # into settling or the gait
        assert p.poll() is None, "the walk ended before the signal"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, (out, err)
    assert err.strip().splitlines() == ["interrupted"]  # no traceback, no rerun warning
    assert len(RrdReader(rrd).recordings()) == 1


@pytest.mark.parametrize("value, kw, ok", [
    (1, {}, True), (2.5, {}, True), (0, {"low": 0}, True), (0, {"low": 0, "strict": True}, False),
    (-1e-9, {"low": 0}, False), (True, {}, False), ("1", {}, False), (None, {}, False),
    (float("nan"), {}, False), (float("inf"), {}, False), (10 ** 400, {}, False),
])
def test_check_number_takes_finite_numbers_only(value, kw, ok):
    """Shared by every parser: a bool is not a number, a 400-digit integer is not finite (it
    used to escape as OverflowError from the scenario, catalog and sweep parsers)."""
    from conro_mj.errors import check_number

    if ok:
        assert check_number(value, "x", **kw) == float(value)
    else:
        with pytest.raises(InputError, match=r"^x must be a (positive )?finite number"):
            check_number(value, "x", **kw)


@pytest.mark.parametrize("value", [True, 1.0, "3", None, [1]])
def test_check_int_refuses_what_is_not_an_integer(value):
    from conro_mj.errors import check_int

    with pytest.raises(SpecError, match="^n must be an integer, got "):
        check_int(value, "n", SpecError)
    assert check_int(7, "n") == 7
