"""reconfigure: a scenario in which the robot changes shape while it runs."""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path

from conro_mj.cli import UsageError, _decided
from conro_mj.cli.arguments import CATALOG_HELP, _count, _seconds
from conro_mj.paths import VIDEO_SUFFIXES, check_output


def register(subparsers) -> None:
    from conro_mj.runs.scenario import named

    rc = subparsers.add_parser(
        "reconfigure", help="run a scenario in which the robot changes shape",
        description="A scenario (file or shipped name: catalog/scenarios) drives a run: "
        "latches open and close, modules lose power; the firmware's topology watch notices, "
        "the host re-discovers, re-identifies and switches gaits, all on the physics clock.")
    rc.add_argument("scenario", help="SCENARIO.json or a shipped scenario's name ("
                    + ", ".join(named()) + ")")
    rc.add_argument("--seconds", type=_seconds, default=None,
                    help="run this long instead of the scenario's seconds")
    rc.add_argument("--seed", type=_count, default=None, help="instead of the scenario's seed")
    rc.add_argument("--catalog", default=None, help=CATALOG_HELP)
    rc.add_argument("--json", action="store_true", help="print one JSON object")
    rc.add_argument("--record", metavar="PATH", help="rerun recording path "
                    "(default runs/<time>_<scenario>.rrd)")
    rc.add_argument("--no-record", action="store_true", help="do not write a recording")
    rc.add_argument("--video", metavar="OUT.mp4",
                    help="film the run with MuJoCo's renderer (.mp4, .mkv, .mov or .avi), "
                    "labelled with the time, the gait in effect, each module's role and the "
                    "events as they happen and as the host hears of them")
    rc.set_defaults(func=cmd_reconfigure)


def cmd_reconfigure(args) -> int:
    from conro_mj.control import catalog as cat
    from conro_mj.runs import reconfigure, scenario

    if args.record and args.no_record:
        raise UsageError("--record PATH and --no-record exclude each other")
    catalog = cat.load_catalog(args.catalog)
    overrides = {k: v for k, v in (("seconds", args.seconds), ("seed", args.seed))
                 if v is not None}
    sc = scenario.load_scenario(args.scenario, catalog, overrides)
    recording = None
    if not args.no_record:
        from conro_mj.runs import record

        recording = Path(args.record) if args.record else record.default_path(sc.name)
        check_output(recording, "--record" if args.record else "the recording")
    if args.video:
        check_output(args.video, "--video", VIDEO_SUFFIXES)
    with _film(args.video, sc.seconds) as shot:
        hook = None if shot is None else shot.on_control
        if recording is None:
            outcome = reconfigure.run_scenario(sc, catalog, on_control=hook)
        else:
            from conro_mj.runs.record_scenario import record_scenario

            outcome = record_scenario(sc, recording, catalog, on_control=hook)
    outcome.video = None if args.video is None else str(args.video)
    _decided()
    if args.json:
        print(json.dumps(outcome.to_json()))
        return 0
    for line in reconfigure.summary_lines(outcome):
        print(line)
    if outcome.video:
        print(f"video: {outcome.video}")
    return 0


@contextmanager
def _film(path, seconds: float):
    """A ScenarioFilm writing `path` (None: no film), finished when the block ends."""
    if path is None:
        yield None
        return
    from conro_mj.runs.record_video import Filmer, ScenarioFilm

    with Filmer(path, seconds=seconds) as film:
        yield ScenarioFilm(film)
