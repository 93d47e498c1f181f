"""Bad input at scale: random mutations of valid assembly files (keys deleted, renamed or
retyped, values out of range, nesting changed, huge numbers, unicode, deep nesting) through
load_assembly and the command line. Each is either accepted and builds, or refused with one
line (an InputError; `error: ...` and exit 2); never a traceback, never a hang."""

import contextlib
import json
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings

from conro_mj import cli
from conro_mj.errors import InputError
from conro_mj.robot.assembly import load_assembly
from tests.fuzz_mutations import BASES, mutated_json

CASE_SECONDS = 20  # a case that takes longer has hung (a build takes ~0.1-1 s)


@contextlib.contextmanager
def time_bound(seconds: int):
    """Fail (TimeoutError) if the block runs longer than `seconds` of wall time."""
    def expired(signum, frame):
        raise TimeoutError(f"a fuzz case ran longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def write(path, text: str) -> None:
    path.write_text(text, encoding="utf-8", errors="surrogatepass")  # lone surrogates too


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(text=mutated_json())
def test_mutated_files_are_accepted_and_built_or_refused_in_one_line(text, capsys):
    with tempfile.TemporaryDirectory() as folder:  # one per case: tmp_path is per test
        check_one_case(text, Path(folder), capsys)


def check_one_case(text: str, tmp_path: Path, capsys) -> None:
    path = tmp_path / "fuzz.json"
    write(path, text)
    with time_bound(CASE_SECONDS):
        try:
            load_assembly(path)
            accepted = True
        except InputError as e:
            accepted, message = False, str(e)
            assert message and "\n" not in message and len(message) < 400
        out = tmp_path / "out" / "robot.xml"
        code = cli.main(["assemble", str(path), "--out", str(out)])
    captured = capsys.readouterr()
    if accepted:
        assert code == 0 and out.exists(), captured.err
    else:
        assert code == 2 and not out.exists()
        assert captured.err.splitlines() == [f"error: {message}"]


SHELL_CASES = {
    "huge.json": json.dumps(BASES["snake3"]).replace("0.3", "1" + "0" * 400),
    "deep.json": json.dumps(BASES["quadruped"]).replace(
        '"port": 3', '"port": ' + "[" * 50000 + "]" * 50000),
    "unicode.json": json.dumps(BASES["loop6"]).replace('"joints"', '"j\\u00f6ints\\ud800"'),
}


def test_mutated_files_from_the_shell_fail_in_one_line_each(tmp_path):
    for name, text in SHELL_CASES.items():
        write(tmp_path / name, text)
    files = [str(tmp_path / name) for name in SHELL_CASES]
    r = subprocess.run([sys.executable, "-m", "conro_mj.cli", "identify", *files],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 3 and all(line.startswith("error: ") for line in lines)
    assert [line.split(": ")[1] for line in lines] == files
    r = subprocess.run([sys.executable, "-m", "conro_mj.cli", "assemble", files[1],
                        "--out", str(tmp_path / "x.xml")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert not (tmp_path / "x.xml").exists()
