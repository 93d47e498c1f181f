"""Hand-placed IR scenes shared by the IR and docking tests: a 2-snake with a spare module
held in front of its free active port, and a plate standing between two faces."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from conro_mj.physics.sim import Sim
from conro_mj.robot import geometry, shapes
from conro_mj.robot.assembly import Spare
from conro_mj.robot.model import compile_mjcf


def spare_snake(host="tail"):
    """A 2-snake (host cable as shapes.snake takes it) with a spare module 12 lying far
    away, to be placed by hand."""
    a = shapes.snake(2, host=host)
    return dataclasses.replace(a, spare=(Spare(12, (0.5, 0.5, 0.02)),))


def hold_spare(sim, gap, yaw=0.0, side=0.0):
    """Put spare 12's passive end face (port 3) `gap` in front of module 2's free active
    port, turned by `yaw` about the face's up axis and moved `side` m sideways."""
    pose = sim.module_pose(2) @ geometry.dock_pose(1, "belly-down", 3)
    pose = pose @ geometry.transform(None, [gap, side, 0])  # back off along the dock axis
    face = geometry.face_pose(3)
    turn = face @ geometry.transform(geometry.rot_z(yaw)) @ np.linalg.inv(face)
    sim.place_free_module(12, pose @ turn)


def with_plate(robot, sim, distance):
    """The robot and a sim in sim's state with a 2 mm plate standing `distance` (m) in front
    of module 2's active face (a collision geom between it and what it faces)."""
    face = robot.modules[2].port_site[1]
    centre = sim.data.site_xpos[face] + distance * sim.data.site_xmat[face].reshape(3, 3)[:, 0]
    robot.mjcf_model.worldbody.add("geom", type="box", size=(0.001, 0.03, 0.03),
                                   pos=centre.tolist(), contype=0, conaffinity=0)
    blocked = dataclasses.replace(robot, model=compile_mjcf(robot.mjcf_model))
    sim2 = Sim(blocked)
    sim2.data.qpos[:] = sim.data.qpos
    mujoco.mj_forward(blocked.model, sim2.data)
    return blocked, sim2
