"""The rerun recording of a run in which the shape changes, all on one clock (sim_time = run time).

The motion, joint series and IR links come from record.Recorder (which follows each rebuilt
scene); on top: each event (asked, done, heard of by the host, re-discovered), every module's
latch state, the gait running, the IR strength during a guided approach, every frame of the
firmware (watch probes, change reports, re-discoveries) and, after each re-discovery, the
graph, C1 and C2 the host then holds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from conro_mj.robot import module as mod
from conro_mj.runs.reconfigure import Outcome, Run
from conro_mj.runs.record import Recorder, recording_id
from conro_mj.runs.record_discovery import (
    adjacency_edges,
    discovery_text,
    frame_level,
    matrix_image,
    payload_of,
)
from conro_mj.runs.scenario import Scenario

__all__ = ["ScenarioRecorder", "record_scenario"]


class ScenarioRecorder:
    """A scenario run's rerun recording. Use `on_control` as the Run's hook, then
    `log_outcome(run, outcome)`; close it (or use it with `with`, which closes it also when
    an exception ends the block).

    Args:
        path: the .rrd to write.
        scenario: the scenario run (its name, and the inputs its recording id comes from).
    """

    def __init__(self, path: str | Path, scenario: Scenario):
        extra = "|".join(repr(e) for e in scenario.events) + f"|loss={scenario.loss}"
        self.base = Recorder(path, name=scenario.name, recording_id=recording_id(
            scenario.assembly, scenario.seconds, scenario.seed, extra))
        self.rec = self.base.rec
        self._robot = None
        self.strength: list[tuple[float, float]] = []

    def __enter__(self) -> ScenarioRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def on_control(self, run: Run, t: float) -> None:
        """The Run's hook (every control period): the motion through `Recorder.on_control`
        (following a rebuilt scene), the IR strength during a guided approach."""
        sim = run.sim
        if self.base.started and sim.robot is not self._robot:
            self.base.rebind(sim)
        self._robot = sim.robot
        targets = sim.targets()
        every = {m: {j: float(targets[h.actuator[j]]) for j in mod.JOINTS}
                 for m, h in sim.robot.modules.items()}
        self.base.on_control(sim, t, every, run.links)
        if run.docking is not None:
            self.strength.append((t, float(run.docking.heard())))

    def log_outcome(self, run: Run, outcome: Outcome) -> None:
        """Everything known after the run: events, latch states, gaits, frames, discoveries."""
        rec = self.rec
        self._events(outcome)
        self._latches(run, outcome)
        for seg in outcome.segments:
            self.base.at(sim_time=seg.from_s)
            name = seg.identified or "unknown shape"
            rec.log("/gait/running", rr.TextLog(f"{name}: {seg.gait_source} gait on modules "
                                                f"{seg.modules}", level="INFO"))
        if self.strength:
            t, s = zip(*self.strength, strict=True)
            rec.send_columns("/docking/strength", indexes=[rr.TimeColumn(
                "sim_time", duration=np.array(t))], columns=rr.Scalars.columns(scalars=s))
        trace = run.watch.net.trace or []
        if trace:
            rec.send_columns("/firmware/frames", indexes=[rr.TimeColumn(
                "sim_time", duration=np.array([e.start for e in trace]))],
                columns=rr.TextLog.columns(text=[_frame(e) for e in trace],
                                           level=[frame_level(e) for e in trace]))
        for found in outcome.rediscoveries:
            r = found.result
            self.base.at(sim_time=found.finished_s)
            for name in ("C1", "C2"):
                rec.log(f"/discovery/{name}", rr.Image(matrix_image(getattr(r, name)),
                                                       magnification_filter="Nearest"))
            nodes = [str(n) for n in r.order]
            rec.log("/discovery/graph", rr.GraphNodes(nodes, labels=nodes),
                    rr.GraphEdges([(str(a), str(b)) for a, b in adjacency_edges(r.adjacency)],
                                  graph_type="undirected"))
            text = (f"**{found.reason}** discovery, {found.started_s:.3f}-{found.finished_s:.3f} s"
                    f", {found.messages} messages\n\n" + discovery_text(r))
            rec.log("/discovery/summary", rr.TextDocument(text, media_type="text/markdown"))
        rec.reset_time()

    def _events(self, outcome: Outcome) -> None:
        rows = []
        for e in outcome.events:
            what = f"{e.kind} module {e.module}"
            rows.append((e.at, f"{what}: asked", "INFO"))
            if not e.ok:
                rows.append((e.at, f"{what}: failed ({e.reason})", "WARN"))
                continue
            if e.detected_s is not None:
                rows.append((e.detected_s, f"{what}: the host hears of it", "INFO"))
            if e.rediscovered_s is not None:
                rows.append((e.rediscovered_s, f"{what}: re-discovered, now "
                             f"{e.identified or 'an unknown shape'} ({e.gait_source} gait)",
                             "INFO"))
        if rows:
            rows.sort(key=lambda r: r[0])
            t, text, level = zip(*rows, strict=True)
            self.rec.send_columns("/events", indexes=[rr.TimeColumn(
                "sim_time", duration=np.array(t))], columns=rr.TextLog.columns(
                text=list(text), level=list(level)))

    def _latches(self, run: Run, outcome: Outcome) -> None:
        """Each module's latch (1 closed, 0 open): at the start, and at every latch event."""
        closed = {m: m in {d.active for d in run.scenario.assembly.docks}
                  for m in run.sim.robot.modules}
        changes = [(0.0, dict(closed))]
        for e in outcome.events:
            if e.ok and e.kind in ("undock", "dock", "merge"):
                closed[e.module] = e.kind != "undock"
                changes.append((e.done_s, dict(closed)))
        times = np.array([t for t, _ in changes])
        for m in run.sim.robot.modules:
            self.rec.send_columns(f"/latches/m{m}", indexes=[rr.TimeColumn(
                "sim_time", duration=times)], columns=rr.Scalars.columns(
                scalars=np.array([float(c[m]) for _, c in changes])))

    def close(self) -> Path:
        """Send what is buffered and finish the file; returns its path."""
        return self.base.close()


def _frame(e) -> str:
    kind = type(payload_of(e)).__name__
    far = "nowhere" if e.receiver is None else f"m{e.receiver[0]}.p{e.receiver[1]}"
    lost = " (lost)" if e.lost else ""
    return f"{kind} m{e.sender[0]}.p{e.sender[1]} -> {far}{lost}"


def record_scenario(scenario: Scenario, path: str | Path, catalog=None,
                    on_control=None) -> Outcome:
    """Run a scenario with its recording.

    Args:
        scenario: what to run.
        path: the .rrd to write.
        catalog: the catalog to identify against (None: the built-in one).
        on_control: another `Run` hook called after the recorder's (a ScenarioFilm's).

    Returns:
        The run's Outcome, its `recording` the path of the .rrd.
    """
    with ScenarioRecorder(path, scenario) as recorder:
        def hook(run, t):
            recorder.on_control(run, t)
            if on_control is not None:
                on_control(run, t)

        run = Run(scenario, catalog, on_control=hook, trace=True)
        outcome = run.run()
        recorder.log_outcome(run, outcome)
    outcome.recording = str(recorder.base.path)
    return outcome
