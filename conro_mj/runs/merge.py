"""A merge during a run: the host's free active face finds another robot and docks onto it.

The host knows its own robot (the last discovery, the gait it walks with) and nothing of the
other one. The merge draws the face back into the dock's bend (control/merge_dock.py),
searches and closes in by crawling with its own gait (control/approach.py), then docks
(merge_dock.merge_dock). Every servo period is one period of the run's whole world: the
firmware, the IR layer, the recording and other due events go on meanwhile.
"""

from __future__ import annotations

from conro_mj.control import approach, merge_dock
from conro_mj.robot import module as mod

__all__ = ["Merge"]


class _RunEnded(Exception):
    """The run's time ran out during the merge."""


class Merge:
    """Module `active`'s merge in `run` (reconfigure.Run), crawling with the `gait` the host
    walks with on its `mapping`. ValueError, with the reason, when the robot cannot: no
    chain behind the face to move it (merge_dock.arm_of), or no crawl that carries the face
    forwards and can be steered (approach.crawl_of)."""

    def __init__(self, run, active: int, gait, mapping: dict[int, str]):
        self.run_, self.active = run, active
        self.arm = merge_dock.arm_of(run.known, active)
        self.body = run.world.merge_body(self.arm, run.scenario.seed, self._tick)
        self.crawl = approach.crawl_of(self.arm, gait, mapping, self.body.angles())
        self.stage = "draw back"
        self.seconds = 0.0

    def _tick(self) -> None:
        r = self.run_
        if r.time >= r.scenario.seconds - 1e-9:
            raise _RunEnded
        r.tick()

    def heard(self) -> float:
        """What the face's receiver reads now (the recording's strength curve)."""
        return self.run_.world.heard_by(self.active)

    def broken(self) -> str | None:
        """Nothing stops a merge from outside it (its own time-outs end it)."""
        return None

    def run(self) -> tuple[bool, str]:
        """Draw back, approach, dock: (latched, why not)."""
        t0 = self.run_.time
        try:
            if merge_dock.draw_back(self.arm, self.body):
                return True, ""
            self.stage = "approach"
            found = approach.approach(self.arm, self.body, self.crawl)
            if found.latched:
                return True, ""
            if not found.ready:
                return False, f"approach: {found.reason}"
            self.stage = "dock"
            docked = merge_dock.merge_dock(self.arm, self.body, mod.MERGE_TIMEOUT_S)
            return docked.latched, "" if docked.latched else f"dock: {docked.reason}"
        except _RunEnded:
            return False, f"the run ended during the merge ({self.stage})"
        finally:
            self.seconds = self.run_.time - t0
