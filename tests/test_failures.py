"""Failures are one line: a write that fails, a cluster that does not answer, a Ctrl-C
during a Ray run or after the result, a size too large to enumerate. Each command runs as
a real process (`python -m conro_mj.cli`, this checkout), signals are real."""

import math
import os
import resource
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from conro_mj import paths
from conro_mj.topology import enumerate as en

ROOT = Path(__file__).resolve().parents[1]
FULL = Path("/dev/full")
needs_dev_full = pytest.mark.skipif(not FULL.exists(), reason="no /dev/full here")


def cli(*args: str, env: dict | None = None, **kw) -> subprocess.Popen:
    """`conro-mj ARGS` as a process of its own session (a Ctrl-C reaches all of it)."""
    kw.setdefault("stdout", subprocess.PIPE)
    return subprocess.Popen([sys.executable, "-m", "conro_mj.cli", *args], cwd=ROOT,
                            env=dict(os.environ, MUJOCO_GL="egl", **(env or {})),
                            stderr=subprocess.PIPE, text=True, start_new_session=True, **kw)


def finish(p: subprocess.Popen, timeout: float = 240) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of a command; one still running after `timeout` s is
    killed with its whole process group (and the test fails)."""
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        raise
    return p.returncode, out, err


def sweep_spec(folder: Path, seconds: float, scales: list[float]) -> str:
    """A sweep spec file: the quadruped with its period scaled by each of `scales`."""
    import json

    spec = folder / "spec.json"
    spec.write_text(json.dumps({"robots": ["quadruped"], "seconds": seconds, "settle_s": 0.2,
                                "grid": {"period_scale": scales}}))
    return str(spec)


def assert_one_error_line(code: int, err: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err


# --- writes -------------------------------------------------------------------------------

@needs_dev_full
@pytest.mark.parametrize("args", [
    ("walk", "quadruped", "--seconds", "0.2", "--record", str(FULL)),
    ("assemble", "quadruped", "--out", str(FULL)),
    ("atlas", "--modules", "1", "--seconds", "0.2", "--workers", "0", "--out", str(FULL)),
    ("sweep", "{spec}", "--workers", "0", "--out", str(FULL)),
], ids=["record", "assemble", "atlas-csv", "sweep-csv"])
def test_a_full_disk_is_one_line_and_exit_2(args, tmp_path):
    spec = sweep_spec(tmp_path, 0.2, [1.0])
    code, _, err = finish(cli(*[a.format(spec=spec) for a in args]))
    assert_one_error_line(code, err)
    assert "No space left on device" in err
    assert not list(Path("/dev").glob(".full.*"))  # no temporary file left beside it


@pytest.mark.parametrize("args", [
    ("catalog", "list", "--json"),
    ("walk", "quadruped", "--seconds", "0.2", "--no-record"),
], ids=["catalog", "walk"])
def test_stdout_that_cannot_be_written_is_one_line_or_a_quiet_broken_pipe(args):
    from conro_mj.cli import EXIT_BROKEN_PIPE

    if FULL.exists():
        with FULL.open("w") as full:
            code, _, err = finish(cli(*args, stdout=full))
        assert_one_error_line(code, err)
        assert "No space left on device" in err
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line (`| head` that finished)
    try:
        code, _, err = finish(cli(*args, stdout=write))
    finally:
        os.close(write)
    assert code == EXIT_BROKEN_PIPE and err == ""


def _file_size_limit(limit: int):
    """A child whose files cannot grow past `limit` bytes: writes fail as on a full disk."""
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


@pytest.mark.parametrize("args,limit", [
    (("--record", "{dir}/run.rrd"), 300_000),  # a 2 s walk records ~650 kB
    (("--no-record", "--video", "{dir}/run.mp4"), 30_000),  # and films ~60 kB
], ids=["recording", "video"])
def test_a_write_that_fails_mid_run_leaves_nothing(tmp_path, args, limit):
    out = tmp_path / "out"
    args = [a.format(dir=out) for a in args]
    p = cli("walk", "quadruped", "--seconds", "2", *args, preexec_fn=_file_size_limit(limit))
    code, stdout, err = finish(p)
    assert_one_error_line(code, err)
    assert stdout == ""  # no result of a run whose output is lost
    assert list(out.iterdir()) == []  # neither the file nor its temporary


def test_a_folder_that_vanishes_before_the_end_is_a_write_error(tmp_path):
    import shutil

    from conro_mj.runs.record import Recorder

    folder = tmp_path / "runs"
    rec = Recorder(folder / "run.rrd")
    shutil.rmtree(folder)
    with pytest.raises(paths.WriteError, match=r"cannot write the recording .*run\.rrd"):
        rec.close()
    assert not folder.exists()


def test_a_refused_rename_leaves_neither_file(tmp_path, monkeypatch):
    # (root ignores file permissions, so the refusal is injected where it would come)
    def refuse(src, dst):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(paths.os, "replace", refuse)
    with pytest.raises(paths.WriteError, match="Permission denied"):
        paths.write_files({tmp_path / "a.xml": "<a/>", tmp_path / "a.stl": b"solid"})
    assert list(tmp_path.iterdir()) == []


def test_written_files_are_whole_and_keep_the_usual_mode(tmp_path):
    target = tmp_path / "deep" / "rows.csv"
    paths.write_files({target: "a,b\r\n"})
    assert target.read_bytes() == b"a,b\r\n" and list(target.parent.iterdir()) == [target]
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


# --- a cluster that does not answer -------------------------------------------------------

def test_an_address_where_nothing_listens_fails_at_once():
    t0 = time.perf_counter()
    code, _, err = finish(cli("tune", "quadruped", "--address", "127.0.0.1:1"), timeout=60)
    elapsed = time.perf_counter() - t0
    assert_one_error_line(code, err)
    assert "127.0.0.1:1" in err and "no Ray cluster answers" in err
    assert elapsed < 15


def test_an_address_that_answers_but_is_not_ray_fails_within_15_s(tmp_path):
    import socket

    with socket.socket() as server:  # accepts connections, never speaks Ray
        server.bind(("0.0.0.0", 0))
        server.listen(8)
        port = server.getsockname()[1]
        t0 = time.perf_counter()
        p = cli("sweep", sweep_spec(tmp_path, 0.2, [1.0]), "--out", str(tmp_path / "a.csv"),
                "--address", f"127.0.0.1:{port}")
        code, _, err = finish(p, timeout=60)
    elapsed = time.perf_counter() - t0
    assert code == 2 and "Traceback" not in err
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, err  # (Ray's own C++ retry warnings may come beside it)
    assert elapsed < 15 + 5  # the 10 s budget, the command's start and its end


def test_a_malformed_address_is_refused():
    from conro_mj.errors import InputError
    from conro_mj.runs import engine

    assert engine.gcs_endpoint("10.0.0.5:6379") == ("10.0.0.5", 6379)
    assert engine.gcs_endpoint("ray://head:10001") == ("head", 10001)
    assert engine.gcs_endpoint("[::1]:6379") == ("::1", 6379)
    assert engine.gcs_endpoint("auto") is None
    for bad in ("head", "head:", "head:port", ":6379", "head:70000"):
        with pytest.raises(InputError, match="HOST:PORT"):
            engine.gcs_endpoint(bad)


# --- Ctrl-C -------------------------------------------------------------------------------

def _processes_tagged(tag: str) -> list[str]:
    """Command lines of the live processes whose environment carries `tag` (the command
    and every process Ray started for it inherit it)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            env = Path(f"/proc/{pid}/environ").read_bytes()
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if tag.encode() in env and int(pid) != os.getpid():
            found.append(cmd.decode(errors="replace")[:100])
    return found


def _wait_for(tag: str, what: str, timeout: float = 120) -> None:
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        if any(what in c for c in _processes_tagged(tag)):
            return
        time.sleep(0.1)
    raise AssertionError(f"no {what!r} process within {timeout} s")


def _interrupt(args: tuple[str, ...], when: str) -> None:
    """Run a Ray command, Ctrl-C it (SIGINT to its whole process group, as a terminal does)
    when a process matching `when` exists; exit 130, no traceback, no Ray process left."""
    tag = f"CONRO_TEST_{uuid.uuid4().hex}"
    p = cli(*args, env={tag: "1"})
    try:
        _wait_for(tag, when)
        os.killpg(p.pid, signal.SIGINT)
        code, _, err = finish(p, timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert code == 130, err
    assert "Traceback" not in err and "Check failed" not in err, err
    assert err.strip().splitlines()[-1] == "interrupted"
    deadline = time.perf_counter() + 10  # the shutdown's last SIGKILLs land
    while _processes_tagged(tag) and time.perf_counter() < deadline:
        time.sleep(0.2)
    assert _processes_tagged(tag) == []


ATLAS = ("atlas", "--modules", "4", "--workers", "2", "--seconds", "5")


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc")
@pytest.mark.parametrize("args,when", [
    (ATLAS, "gcs_server"),  # while Ray is starting (it used to leave its agents behind)
    (ATLAS, "ray::"),  # while the runs run
    (("tune", "quadruped", "--evals", "20", "--seconds", "2", "--workers", "2"), "ray::"),
    (("sweep", "{spec}", "--out", "{dir}/rows.csv", "--workers", "2"), "ray::"),
], ids=["atlas-starting", "atlas-running", "tune", "sweep"])
def test_ctrl_c_during_a_ray_run_exits_130_and_leaves_no_ray_process(args, when, tmp_path):
    spec = sweep_spec(tmp_path, 3.0, [0.8, 0.9, 1.0, 1.1, 1.2, 1.3])
    _interrupt(tuple(a.format(spec=spec, dir=tmp_path) for a in args), when)
    assert not (tmp_path / "rows.csv").exists()  # an interrupted sweep writes no table


def test_ctrl_c_after_the_result_is_printed_exits_0():
    p = cli("atlas", "--modules", "2", "--seconds", "0.2", "--workers", "1")
    line = p.stdout.readline()  # the result (flushed before the clean-up)
    assert line.startswith("2 modules:"), line
    os.killpg(p.pid, signal.SIGINT)  # Ray is still being shut down
    code, _, err = finish(p, timeout=60)
    assert code == 0, err
    assert "interrupted" not in err and "Traceback" not in err


# --- sizes too large to enumerate ---------------------------------------------------------

@pytest.mark.parametrize("args", [("enumerate", "--max-modules", "99"),
                                  ("atlas", "--modules", "30")])
def test_a_size_that_would_take_hours_is_refused_with_the_estimate(args):
    code, _, err = finish(cli(*args), timeout=60)
    assert_one_error_line(code, err)
    assert "would take about" in err and "years" in err and "--force" in err


def test_the_refusal_follows_the_measured_growth():
    slope, _ = en._fit(en.MEASURED_S)
    assert 4 < math.exp(slope) < 7  # each module ~5x the trees and the time
    for n, seconds in en.MEASURED_S.items():  # the fit passes near every measurement
        assert en.estimate_seconds(n) == pytest.approx(seconds, rel=0.35)
    refused = [n for n in range(1, 16) if en.estimate_seconds(n) > en.LIMIT_S]
    assert refused == list(range(refused[0], 16)) and refused[0] > max(en.MEASURED_S)
    en.check_size(refused[0], "--modules", force=True)  # asked for: accepted
    with pytest.raises(Exception, match="would take about"):
        en.check_size(refused[0], "--modules")
