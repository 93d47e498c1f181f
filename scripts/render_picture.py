"""Render a still of a catalog robot mid-gait with MuJoCo's renderer (EGL, headless) to PNG.

Used for the README's picture: python scripts/render_picture.py quadruped assets/quadruped.png
"""

from __future__ import annotations

import argparse
import sys

import imageio.v3 as iio

from conro_mj.control import catalog as cat  # first: conro_mj sets MUJOCO_GL=egl for mujoco
from conro_mj.runs import pipeline


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("robot", help="catalog entry")
    p.add_argument("out", help="PNG path")
    p.add_argument("--at", type=float, default=2.0, help="gait time of the still, s")
    p.add_argument("--size", default="800x500", help="WIDTHxHEIGHT")
    args = p.parse_args(argv)
    import mujoco

    width, height = (int(v) for v in args.size.split("x"))
    catalog = cat.load_catalog()
    spec = cat.find(catalog, args.robot)
    image = {}

    def grab(sim, t, targets, links):
        if "png" in image or t < args.at:
            return
        sim.model.vis.global_.offwidth = max(sim.model.vis.global_.offwidth, width)
        sim.model.vis.global_.offheight = max(sim.model.vis.global_.offheight, height)
        with mujoco.Renderer(sim.model, height, width) as renderer:
            cam = mujoco.MjvCamera()
            cam.lookat[:] = sim.com()
            cam.distance, cam.azimuth, cam.elevation = 0.6, 120.0, -28.0
            renderer.update_scene(sim.data, cam)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # llvmpipe acne
            image["png"] = renderer.render()

    pipeline.walk(spec.assembly, seconds=args.at + 0.05, catalog=catalog, on_control=grab)
    iio.imwrite(args.out, image["png"])
    print(f"wrote {args.out} ({width}x{height}, {args.robot} at t = {args.at} s of its gait)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
