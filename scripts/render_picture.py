"""Render a still of a robot mid-gait with MuJoCo's renderer (EGL, headless) to PNG: the
whole robot framed, with shadows, a sky and a 0.1 m floor grid, optionally labelled.

Used for the README's picture:
    python scripts/render_picture.py quadruped assets/quadruped.png --label --roles
"""

from __future__ import annotations

import argparse
import math
import sys

import imageio.v3 as iio

from conro_mj.cli.arguments import _finite  # first: conro_mj sets MUJOCO_GL=egl for mujoco
from conro_mj.control import catalog as cat
from conro_mj.errors import InputError
from conro_mj.paths import check_output, write_files
from conro_mj.robot import shapes
from conro_mj.runs import pipeline
from conro_mj.runs.record_video import gait_title, picture


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r}: WIDTHxHEIGHT, e.g. 800x500") from None
    if width < 16 or height < 16:
        raise argparse.ArgumentTypeError(f"size {text!r}: at least 16x16 pixels")
    return width, height


def _gait_time(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--at {text!r}: a number of seconds") from None
    if not (math.isfinite(value) and 0 <= value <= 600):
        raise argparse.ArgumentTypeError(f"--at {text}: between 0 and 600 s of gait")
    return value


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("robot", help="robot name or assembly file (catalog or synthesized gait)")
    p.add_argument("out", help="PNG path (its folder is made)")
    p.add_argument("--at", type=_gait_time, default=2.0, help="gait time of the still, s")
    p.add_argument("--size", type=_size, default=(800, 500), help="WIDTHxHEIGHT")
    p.add_argument("--azimuth", type=_finite, default=120.0, help="camera azimuth, deg")
    p.add_argument("--elevation", type=_finite, default=-28.0,
                   help="camera elevation, deg (the sky shows from about -10)")
    p.add_argument("--label", action="store_true",
                   help="caption: what was identified, the gait's source and the time")
    p.add_argument("--roles", action="store_true", help="each module's ID and role on it")
    args = p.parse_args(argv)
    try:
        out = check_output(args.out, "the picture", (".png",))
        robot = shapes.builder_or_file(args.robot)
        if robot is None:
            raise InputError(f"{args.robot!r} is neither a robot name "
                             f"({', '.join(shapes.BUILDERS)}) nor an assembly file")
        png = _render(robot, args)
        write_files({out: png}, "the picture")
    except InputError as e:  # a bad file, name or path: one line, nothing written
        print(f"error: {e}", file=sys.stderr)
        return 2
    width, height = args.size
    print(f"wrote {out} ({width}x{height}, {args.robot} at t = {args.at} s of its gait)")
    return 0


def _render(robot, args) -> bytes:
    """The still as PNG bytes: the robot walked to gait time `args.at`."""
    width, height = args.size
    catalog = cat.load_catalog()
    image, seen = {}, {}

    def grab(sim, t, targets, links):
        if "png" not in image and t >= args.at - 1e-9:
            caption = ([gait_title(seen["who"], seen["source"]), f"t = {t:.2f} s"]
                       if args.label else [])
            image["png"] = picture(sim, width, height, azimuth=args.azimuth,
                                   elevation=args.elevation, caption=caption,
                                   roles=seen["roles"] if args.roles else None)

    def chosen(walked):
        seen.update(who=walked.identification.match, source=walked.gait_source,
                    roles=walked.mapping)

    pipeline.walk(robot, seconds=args.at + 0.05, catalog=catalog, on_control=grab,
                  on_gait=chosen)
    return iio.imwrite("<bytes>", image["png"], extension=".png")


if __name__ == "__main__":
    sys.exit(main())
