"""Render a still of a robot mid-gait with MuJoCo's renderer (EGL, headless) to PNG: the
whole robot framed, with shadows, a sky and a 0.1 m floor grid, optionally labelled.

Used for the README's picture:
    python scripts/render_picture.py quadruped assets/quadruped.png --label --roles
"""

from __future__ import annotations

import argparse
import sys

import imageio.v3 as iio

from conro_mj.control import catalog as cat  # first: conro_mj sets MUJOCO_GL=egl for mujoco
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("robot", help="robot name or assembly file (catalog or synthesized gait)")
    p.add_argument("out", help="PNG path")
    p.add_argument("--at", type=float, default=2.0, help="gait time of the still, s")
    p.add_argument("--size", type=_size, default=(800, 500), help="WIDTHxHEIGHT")
    p.add_argument("--azimuth", type=float, default=120.0, help="camera azimuth, deg")
    p.add_argument("--elevation", type=float, default=-28.0, help="camera elevation, deg")
    p.add_argument("--label", action="store_true",
                   help="caption: what was identified, the gait's source and the time")
    p.add_argument("--roles", action="store_true", help="each module's ID and role on it")
    args = p.parse_args(argv)
    robot = shapes.builder_or_file(args.robot)
    if robot is None:
        p.error(f"{args.robot!r} is neither a robot name nor an assembly file")
    width, height = args.size
    catalog = cat.load_catalog()
    image, seen = {}, {}

    def grab(sim, t, targets, links):
        if "png" not in image and t >= args.at:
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
    iio.imwrite(args.out, image["png"])
    print(f"wrote {args.out} ({width}x{height}, {args.robot} at t = {args.at} s of its gait)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
