"""Many independent simulations on Ray: a local instance on all cores, or a running cluster.

Sweeps, atlases and tuning all evaluate thousands of independent runs; this module is the
one way they are spread out. Tasks are plain, picklable data (assembly dicts, gait JSON,
numbers), never live MuJoCo objects: each worker builds its own model. Results come back in
task order whatever the workers' timing, so the same tasks give the same table on one core,
two cores or a cluster. A task that raises becomes a `TaskError` in its slot instead of
ending the batch.

Cluster recipe (docs/commands.md): `ray start --head` on one machine, `ray start
--address=HEAD:6379` on the others, every machine with conro_mj installed; then pass
`address="HEAD:6379"` (or `--address` on the command line).
"""

from __future__ import annotations

import logging
import os
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from conro_mj.errors import InputError

__all__ = ["ADDRESS_TIMEOUT_S", "EngineInfo", "TaskError", "gcs_endpoint", "map_tasks", "probe",
           "start", "started", "stop"]


@dataclass(frozen=True)
class TaskError:
    """What a failed task left in its result slot: the exception's type and message."""

    kind: str
    message: str
    traceback: str = field(default="", repr=False)

    def __str__(self) -> str:
        return f"{self.kind}: {self.message}"


@dataclass(frozen=True)
class EngineInfo:
    """Where the tasks ran: the Ray address (None for a local instance), its CPUs, and the
    seconds `ray.init` took (reported apart from the runs themselves)."""

    address: str | None
    cpus: int
    startup_s: float


_STARTED: EngineInfo | None = None


# How long joining a cluster may take before `--address` is refused: the TCP probe of its
# GCS port, then ray.init (which, against a port that answers but is not Ray, retries for
# minutes). With the command's own start (2-4 s here) a dead address fails within 15 s.
ADDRESS_TIMEOUT_S = 10.0
PROBE_TIMEOUT_S = 5.0


def gcs_endpoint(address: str) -> tuple[str, int] | None:
    """(host, port) of a cluster address ("HOST:PORT", "[IPv6]:PORT", "ray://HOST:PORT");
    None for "auto" and "local", which Ray resolves itself; InputError for anything else."""
    text = address.strip()
    if text in ("auto", "local"):
        return None
    text = text.removeprefix("ray://")
    host, sep, port = text.rpartition(":")
    host = host.removeprefix("[").removesuffix("]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"--address {address!r}: expected HOST:PORT (e.g. 10.0.0.5:6379)")
    return host, int(port)


def probe(address: str, timeout: float = PROBE_TIMEOUT_S) -> None:
    """Fail fast, with one line, when nothing accepts a connection at a cluster address
    (refused, unreachable, no answer within `timeout` s): ray.init would retry for minutes."""
    import socket

    endpoint = gcs_endpoint(address)
    if endpoint is None:
        return
    try:
        with socket.create_connection(endpoint, timeout=timeout):
            pass
    except TimeoutError:
        raise InputError(f"--address {address}: no Ray cluster answers there (no reply in "
                         f"{timeout:g} s)") from None
    except OSError as e:
        raise InputError(f"--address {address}: no Ray cluster answers there "
                         f"({e.strerror or e})") from None


def _init_within(seconds: float, **kwargs) -> None:
    """ray.init(**kwargs), given up after `seconds` (InputError): it runs in a daemon
    thread, left behind if it hangs (the process is about to end with the error)."""
    import threading

    import ray

    failure: list[BaseException] = []

    def connect():
        try:
            ray.init(**kwargs)
        except BaseException as e:  # noqa: BLE001 - handed to the caller's thread
            failure.append(e)

    thread = threading.Thread(target=connect, name="ray.init", daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        raise InputError(f"--address {kwargs['address']}: no Ray cluster answered within "
                         f"{ADDRESS_TIMEOUT_S:g} s")
    if failure:
        e = failure[0]
        if isinstance(e, ConnectionError | RuntimeError | ValueError):
            why = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise InputError(f"--address {kwargs['address']}: cannot join the Ray cluster "
                             f"({why})") from None
        raise e


class _SigintHeld:
    """SIGINT blocked in this thread while Ray starts (and so in every process it spawns
    then): a Ctrl-C in those seconds is delivered when the block ends, once Ray is whole
    and can be shut down, instead of leaving half-started agents behind."""

    def __enter__(self):
        import signal

        self.held = hasattr(signal, "pthread_sigmask")
        if self.held:
            self.before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        return self

    def __exit__(self, *exc):
        import signal

        if self.held:
            signal.pthread_sigmask(signal.SIG_SETMASK, self.before)


def start(workers: int | None = None, address: str | None = None) -> EngineInfo:
    """Connect to Ray once per process: the cluster at `address`, else a local instance with
    `workers` CPUs (default: all cores). Later calls reuse the connection.

    Raises:
        InputError: no Ray cluster answers at `address` within ADDRESS_TIMEOUT_S.
    """
    global _STARTED
    import time

    t0 = time.perf_counter()
    if address and _STARTED is None:
        probe(address, min(PROBE_TIMEOUT_S, ADDRESS_TIMEOUT_S))
    import ray

    if _STARTED is not None and ray.is_initialized():
        return _STARTED
    if ray.is_initialized():  # inside a Ray worker, or a session opened by the caller
        _STARTED = EngineInfo(address, int(ray.cluster_resources().get("CPU", 1)), 0.0)
        return _STARTED
    quiet = {"include_dashboard": False, "logging_level": logging.ERROR,
             "log_to_driver": False, "configure_logging": True}
    if address:
        with _SigintHeld():
            _init_within(ADDRESS_TIMEOUT_S - (time.perf_counter() - t0), address=address,
                         **quiet)
    else:
        cpus = max(1, int(workers)) if workers else (os.cpu_count() or 1)
        # Local workers inherit this environment: make them import this very package.
        here = str(Path(__file__).resolve().parents[2])
        paths = os.environ.get("PYTHONPATH", "").split(os.pathsep)
        if here not in paths:
            os.environ["PYTHONPATH"] = os.pathsep.join([here, *filter(None, paths)])
        with _SigintHeld():
            ray.init(num_cpus=cpus, **quiet)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    _STARTED = EngineInfo(address, cpus, time.perf_counter() - t0)
    return _STARTED


def started() -> bool:
    """Whether this process is connected to Ray through `start`."""
    return _STARTED is not None


def stop() -> None:
    """Disconnect from Ray (and stop the local instance, if this process started one),
    SIGINT ignored meanwhile: a second Ctrl-C cannot cut the shutdown short."""
    global _STARTED
    import signal
    import threading

    import ray

    if ray.is_initialized():
        main = threading.current_thread() is threading.main_thread()
        before = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            ray.shutdown()
        finally:
            if main:
                signal.signal(signal.SIGINT, before)
    _STARTED = None


def _guarded(fn: Callable[[Any], Any], task: Any) -> Any:
    try:
        return fn(task)
    except Exception as e:  # noqa: BLE001 - a failed run is a row, not the end of a batch
        return TaskError(type(e).__name__, str(e).splitlines()[0] if str(e) else "",
                         traceback.format_exc())


def map_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], *, workers: int | None = None,
              address: str | None = None, progress: bool = False, desc: str = "runs"
              ) -> list[Any]:
    """fn(task) for every task on Ray, results in task order (TaskError where one raised).

    Args:
      fn: a module-level function (Ray ships it by reference) taking one task.
      tasks: picklable task descriptions.
      workers: at most this many tasks run at once (default: every CPU Ray has); a local
        instance is started with this many CPUs if none is running. 0 runs the tasks one
        after another in this process, without Ray (for work nested inside a Ray task).
      address: a Ray cluster to join instead of a local instance.
      progress: a tqdm bar on stderr.
    Returns:
      A list as long as `tasks`.
    """
    if workers is not None and workers < 0:
        raise InputError(f"workers must be a non-negative number of runs at once, got {workers}")
    if workers == 0:
        bar = _bar(len(tasks), desc, progress)
        try:
            out = []
            for t in tasks:
                out.append(_guarded(fn, t))
                bar.update(1)
            return out
        finally:
            bar.close()
    import ray

    info = start(workers, address)
    limit = max(1, min(int(workers) if workers else info.cpus, len(tasks) or 1))
    remote = ray.remote(num_cpus=1)(_guarded)
    fn_ref = ray.put(fn)
    results: list[Any] = [None] * len(tasks)
    pending: dict[Any, int] = {}
    bar = _bar(len(tasks), desc, progress)
    try:
        next_task = 0
        while next_task < len(tasks) or pending:
            while next_task < len(tasks) and len(pending) < limit:
                pending[remote.remote(fn_ref, tasks[next_task])] = next_task
                next_task += 1
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                results[pending.pop(ref)] = ray.get(ref)
                bar.update(1)
    except KeyboardInterrupt:
        if info.address:  # a cluster's workers outlive this process: stop its tasks
            for ref in pending:
                ray.cancel(ref, force=True)
        # A local instance's workers end with ray.shutdown; force-cancelling them first
        # raced their replies ("Check failed ... not pending", exit 1) about 1 run in 12.
        raise
    finally:
        bar.close()
    return results


def _bar(total: int, desc: str, enabled: bool):
    from conro_mj import progress

    return progress.bar(total, desc, enabled, unit="run")
