"""Reading rerun recordings back (rerun.chunk.RrdReader), for the recording tests: rows of
one entity and column, every entity, every chunk's content, and a digest of a recording.

The digest is a change detector, not a check of correctness: tests/recording_digest.json is
a snapshot the code took of its own recordings, re-taken whenever a change of gait or
physics is meant to change what is recorded:
`CONRO_RETAKE_DIGEST=1 python -m pytest tests/runs -k recording_is_unchanged`.
Times enter it rounded to the microsecond: rerun-sdk versions round nanoseconds differently."""

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

__all__ = ["DIGEST", "assert_same_digest", "check_digest", "chunks", "content", "digest",
           "entities", "rows"]


def chunks(path, entity):
    """The chunks of exactly `entity` (the filter also matches its children)."""
    return [c for c in RrdReader(path).stream().filter(content=entity).to_chunks()
            if c.entity_path == entity]


def rows(path, entity, column, timeline=None, mono=False):
    """(time in s or None, value) of every row with `column`, sorted by time on `timeline`;
    `mono`: the component holds one value per row (text), unwrapped."""
    out = []
    for c in chunks(path, entity):
        b = c.to_record_batch()
        if column not in b.schema.names:
            continue
        if timeline is None:
            times = [None] * b.num_rows
        elif timeline in b.schema.names:
            times = [None if v is None else v / 1e9
                     for v in b.column(timeline).cast(pa.int64()).to_pylist()]
        else:
            continue
        values = b.column(column).to_pylist()
        if mono:
            values = [v[0] if v else None for v in values]
        out += [(t, v) for t, v in zip(times, values, strict=True)
                if timeline is None or t is not None]
    return sorted(out, key=lambda r: r[0] if r[0] is not None else -1.0)


def entities(path):
    return {c.entity_path for c in RrdReader(path).stream().to_chunks()}


def content(path):
    """Every chunk's entity and data, without rerun's time-based row ids."""
    out = []
    for c in RrdReader(path).stream().to_chunks():
        b = c.to_record_batch()
        cols = {n: (b.column(n).cast(pa.int64()) if pa.types.is_duration(b.column(n).type)
                    else b.column(n)).to_pylist()
                for n in b.schema.names if n != "rerun.controls.RowId"}
        out.append((c.entity_path, repr(cols)))
    return sorted(out)


DIGEST = Path(__file__).with_name("recording_digest.json")


def digest(path) -> dict[str, dict[str, list]]:
    """Per entity and column (with the timelines it is on): [rows, sha256 of every
    non-float leaf (times in microseconds, texts, ids, colors...), sum of the float leaves,
    sum of their absolute values]. Rows are sorted first, so chunking does not matter."""
    merged: dict[str, dict[str, list]] = {}
    for c in RrdReader(path).stream().to_chunks():
        b = c.to_record_batch()
        times = [n for n in ("sim_time", "link_time") if n in b.schema.names]
        tv = [[None if v is None else round(v / 1000) for v in
               b.column(n).cast(pa.int64()).to_pylist()] for n in times]
        for n in b.schema.names:
            if n != "rerun.controls.RowId" and n not in times:
                key = f"{n}@{','.join(times) or 'static'}"
                merged.setdefault(c.entity_path, {}).setdefault(key, []).extend(
                    zip(zip(*tv, strict=True) if tv else [()] * b.num_rows,
                        b.column(n).to_pylist(), strict=True))
    out: dict[str, dict[str, list]] = {}
    for entity, cols in merged.items():
        for key, pairs in cols.items():
            floats: list[float] = []

            def exact(v, floats=floats):
                if isinstance(v, float):
                    floats.append(v)
                    return "f"
                if isinstance(v, dict):
                    return {k: exact(x) for k, x in sorted(v.items())}
                if isinstance(v, list | tuple):
                    return [exact(x) for x in v]
                return v

            shape = sorted(repr(exact(p)) for p in sorted(pairs, key=repr))
            out.setdefault(entity, {})[key] = [
                len(pairs), hashlib.sha256("\n".join(shape).encode()).hexdigest()[:16],
                float(np.sum(floats)), float(np.sum(np.abs(floats)))]
    return out


def assert_same_digest(got: dict, want: dict, floats: bool = True) -> None:
    """Equal entities, columns, rows and exact leaves; float sums within 1e-9 relative
    (unless `floats` is False: another MuJoCo's numerics move every float of a run)."""
    assert sorted(got) == sorted(want)
    for entity, cols in want.items():
        assert sorted(got[entity]) == sorted(cols), entity
        for key, (n, sha, total, size) in cols.items():
            g = got[entity][key]
            assert g[:2] == [n, sha], (entity, key, g, (n, sha))
            if floats:
                assert g[2] == pytest.approx(total, rel=1e-9, abs=1e-9), (entity, key)
                assert g[3] == pytest.approx(size, rel=1e-9, abs=1e-9), (entity, key)


def check_digest(path, key: str) -> None:
    """The digest of the recording at `path` equals the snapshot's entry `key`: all of it
    under the MuJoCo the snapshot was taken with (its "mujoco" entry), all but the float
    sums under another (a new release moves them; entities, columns, rows and every exact
    leaf must still agree). With CONRO_RETAKE_DIGEST=1 in the environment, the entry is
    re-taken instead (every entry must then be re-taken with the same MuJoCo)."""
    import mujoco

    got = digest(path)
    snapshot = json.loads(DIGEST.read_text()) if DIGEST.exists() else {}
    if os.environ.get("CONRO_RETAKE_DIGEST") == "1":
        snapshot[key] = got
        snapshot["mujoco"] = mujoco.__version__
        runs = sorted(k for k in snapshot if k != "mujoco")
        DIGEST.write_text("{\n" + f" \"mujoco\": {json.dumps(snapshot['mujoco'])},\n" + ",\n".join(
            f" {json.dumps(k)}: {{\n" + ",\n".join(
                f"  {json.dumps(e)}: {json.dumps(cols, sort_keys=True)}"
                for e, cols in sorted(snapshot[k].items())) + "\n }"
            for k in runs) + "\n}\n")
        return
    assert_same_digest(got, snapshot[key], floats=snapshot.get("mujoco") == mujoco.__version__)
