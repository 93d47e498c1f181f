"""Gymnasium environments (`import conro_mj.envs` registers them):
`gymnasium.make("conro_mj/Walk-v0", robot="quadruped")`; the same behind dm_env's interface
for dm_control users: `conro_mj.envs.DmWalkEnv(robot="quadruped")`."""

import gymnasium

from conro_mj.envs.dm import DmWalkEnv
from conro_mj.envs.walk import WalkEnv, resolve_robot

__all__ = ["DmWalkEnv", "WalkEnv", "resolve_robot"]

if "conro_mj/Walk-v0" not in gymnasium.registry:
    gymnasium.register("conro_mj/Walk-v0", entry_point="conro_mj.envs.walk:WalkEnv")
