"""Write the visual meshes of the three module segments into assets/ (reproducible).

The meshes are in the module frame (see conro_mj/robot/module.py), so a segment's geom needs no
offset. Collision uses the boxes of conro_mj.robot.geometry, not these meshes.
Run: python scripts/make_meshes.py [--out assets]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import trimesh

from conro_mj.robot import geometry
from conro_mj.robot import module as mod

PIN_RADIUS = 0.0025  # visual only
PIN_LENGTH = 0.004


def _box(segment: str, shrink: float = 0.0) -> trimesh.Trimesh:
    size = np.array(geometry.SEGMENT_SIZE[segment]) - shrink
    m = trimesh.creation.box(extents=size)
    m.apply_translation([geometry.SEGMENT_CENTER_X[segment], 0, 0])
    return m


def _pin(center, normal) -> trimesh.Trimesh:
    pin = trimesh.creation.cylinder(radius=PIN_RADIUS, height=PIN_LENGTH, sections=12)
    align = trimesh.geometry.align_vectors([0, 0, 1], normal)
    pin.apply_transform(align)
    pin.apply_translation(np.asarray(center) + np.asarray(normal) * PIN_LENGTH / 2)
    return pin


def passive() -> trimesh.Trimesh:
    """The delrin cube with two pins on each of its three docking faces."""
    parts = [_box("passive")]
    for port in mod.PASSIVE_PORTS:
        g = mod.PORT_GEOMETRY[port]
        normal = np.array(g.normal)
        lateral = mod.face_frame(port)[:, 1]
        for side in (-1, 1):
            parts.append(_pin(np.array(g.center) + side * 0.0085 * lateral - normal * 1e-3,
                              normal))
    return trimesh.util.concatenate(parts)


def body() -> trimesh.Trimesh:
    """The servo block with the two servo output hubs (yaw up, pitch sideways), all within
    the block's footprint: the space between it and the joint axes is where the connectors
    swing (module.py, "Joints and the body")."""
    yaw_hub = trimesh.creation.cylinder(radius=0.006, height=mod.BODY_SIZE[2] + 0.002,
                                        sections=24)
    yaw_hub.apply_translation([mod.BODY_X[0] + 0.007, 0, 0])
    pitch_hub = trimesh.creation.cylinder(radius=0.006, height=mod.BODY_SIZE[1] + 0.002,
                                          sections=24)
    pitch_hub.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    pitch_hub.apply_translation([mod.BODY_X[1] - 0.007, 0, 0])
    return trimesh.util.concatenate([_box("body", 0.002), yaw_hub, pitch_hub])


def active() -> trimesh.Trimesh:
    """The active connector: a block with a thin latch plate on its face."""
    plate = trimesh.creation.box(extents=[0.002, 0.02, 0.02])
    plate.apply_translation([mod.HALF_LENGTH - 0.001, 0, 0])
    block = trimesh.creation.box(extents=np.array(geometry.SEGMENT_SIZE["active"]) - [0.002, 0, 0])
    block.apply_translation([geometry.SEGMENT_CENTER_X["active"] - 0.001, 0, 0])
    return trimesh.util.concatenate([block, plate])


MESHES = {"passive": passive, "body": body, "active": active}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "assets"))
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, make in MESHES.items():
        mesh = make()
        path = out / f"{name}.stl"
        mesh.export(path)
        print(f"{path}: {len(mesh.faces)} faces, extents {np.round(mesh.extents * 1000, 1)} mm")


if __name__ == "__main__":
    main()
