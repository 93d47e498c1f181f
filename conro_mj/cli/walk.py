"""walk: the whole pipeline on one robot, then its gait, open loop or steered; a recording,
a video and a plot of the path on request."""

from __future__ import annotations

import json
from pathlib import Path

from conro_mj.cli import EXIT_UNKNOWN, UsageError, _decided, robot_from_arg
from conro_mj.cli.arguments import CATALOG_HELP, _count, _finite, _friction, _friction_arg, _seconds
from conro_mj.errors import InputError
from conro_mj.paths import VIDEO_SUFFIXES, check_output
from conro_mj.robot import shapes


def register(subparsers) -> None:
    w = subparsers.add_parser(
        "walk", help="discover, identify and run the catalog gait",
        description="The whole pipeline: build, settle, IR links, discovery, identification, "
        "then the identified entry's gait through the mapping. Output paths are checked "
        "before anything runs; progress bars appear only when stderr is a terminal; Ctrl-C "
        "stops the run, closes the recording and exits 130.")
    w.add_argument("robot", nargs="?", help="robot name "
                   f"({', '.join(shapes.BUILDERS)}) or assembly JSON file")
    w.add_argument("--assembly", metavar="FILE.json", help="assembly file to walk")
    w.add_argument("--seconds", type=_seconds, default=20.0, help="gait duration (default 20)")
    _friction_arg(w)
    w.add_argument("--catalog", default=None, help=CATALOG_HELP)
    w.add_argument("--json", action="store_true", help="print one JSON object")
    w.add_argument("--record", metavar="PATH", help="rerun recording path "
                   "(default runs/<time>_<robot>.rrd)")
    w.add_argument("--no-record", action="store_true", help="do not write a recording")
    w.add_argument("--viewer", action="store_true",
                   help="also open the rerun viewer (where a display exists)")
    w.add_argument("--plot", metavar="PATH.png",
                   help="draw the top view of the walk's path (.png, .svg or .pdf)")
    w.add_argument("--video", metavar="OUT.mp4",
                   help="render a tracking-camera clip with MuJoCo's renderer (.mp4, .mkv, "
                   ".mov or .avi), labelled with the time, what was identified and each "
                   "module's role")
    w.add_argument("--to", nargs=2, type=_finite, metavar=("X", "Y"), default=None,
                   help="closed loop: walk to the point X m ahead (along the gait's heading) "
                   "and Y m to the left of the start, by the modules' inertial sensors, and "
                   "stop there (docs/steering.md)")
    w.add_argument("--heading", type=_finite, metavar="DEG", default=None,
                   help="closed loop: hold this heading (deg counter-clockwise from the "
                   "gait's heading at the start)")
    w.add_argument("--no-bench", action="store_true",
                   help="with --heading: hold it with no bench calibration (no simulator "
                   "truth anywhere), on the side swing's assumed effect (docs/steering.md)")
    w.add_argument("--seed", type=_count, default=None,
                   help="perturb the start pose (each joint up to 0.5 deg) with this seed")
    w.add_argument("--catalog-only", action="store_true",
                   help="walk only catalog shapes: an unknown one exits 3 instead of walking "
                   "a gait synthesized from its structure")
    w.set_defaults(func=cmd_walk)


def cmd_walk(args) -> int:
    from conro_mj.control import catalog as cat
    from conro_mj.control.gait import CONTROL_PERIOD
    from conro_mj.runs import pipeline

    if args.seconds < CONTROL_PERIOD:  # (finite and at most MAX_SECONDS: its type, _seconds)
        raise UsageError(f"--seconds must be a finite number >= {CONTROL_PERIOD} (one servo "
                         f"command), got {args.seconds}")
    friction = _friction(args.friction)
    if (args.robot is None) == (args.assembly is None):
        raise UsageError("walk needs a robot name or --assembly FILE.json (one of them)")
    robot = args.robot or args.assembly
    assembly = robot_from_arg(robot)
    catalog = cat.load_catalog(args.catalog)
    if args.viewer and args.no_record:
        raise UsageError("--viewer shows the recording; it cannot go with --no-record")
    if args.record and args.no_record:
        raise UsageError("--record PATH and --no-record exclude each other")
    name = Path(robot).stem
    if args.video is not None:
        check_output(args.video, "--video", VIDEO_SUFFIXES)
    if args.plot is not None:
        from conro_mj.runs.plots import FORMATS

        check_output(args.plot, "--plot", FORMATS)
    progress = not args.json  # drawn only when stderr is a terminal (conro_mj/progress.py)
    options = {"seed": args.seed, "gait_source": "catalog" if args.catalog_only else "auto",
               "friction": friction}
    if args.no_bench and args.heading is None:
        raise UsageError("--no-bench is how --heading is held: give --heading DEG")
    if args.to is not None or args.heading is not None:
        from conro_mj.runs.steer import Command

        if args.to is not None and args.heading is not None:
            raise UsageError("--to X Y and --heading DEG exclude each other")
        try:
            options["steer"] = Command(heading_deg=args.heading or 0.0, goal=args.to,
                                       bench=not args.no_bench)
        except InputError as e:
            raise UsageError(f"--to/--heading: {e}") from None
    recording = None
    if not args.no_record:
        from conro_mj.runs import record

        recording = Path(args.record) if args.record else record.default_path(name)
        check_output(recording, "--record" if args.record else "the recording")
        run, recording = record.record_walk(assembly, recording, args.seconds, catalog=catalog,
                                            spawn_viewer=args.viewer, name=name,
                                            video=args.video, progress=progress, **options)
    elif args.video:
        from conro_mj.runs import record

        run, _ = record.render_video(assembly, args.video, args.seconds, catalog=catalog,
                                     progress=progress, **options)
    else:
        run = pipeline.walk(assembly, seconds=args.seconds, catalog=catalog, progress=progress,
                            **options)
    run.recording = None if recording is None else str(recording)
    run.video = None if args.video is None else str(args.video)
    if args.plot and run.walk is not None:
        from conro_mj.runs.plots import walk_figure

        extra = {}
        if run.steering is not None:
            st = run.steering
            extra["estimated"] = st.to_world(st.trace[:, 2:4])
            if st.command.goal is not None:
                extra["goal"] = st.to_world(st.command.goal)[0]
        walk_figure(run.walk, args.plot, f"{name}: {run.walk.distance_m:.3f} m along the "
                    f"heading in {run.walk.seconds:g} s", **extra)
    _decided()
    if args.json:
        print(json.dumps(run.to_json()))
    else:
        for line in pipeline.summary_lines(run):
            print(line)
        if args.plot and run.walk is not None:
            print(f"plot: {args.plot}")
    return EXIT_UNKNOWN if run.walk is None else 0
