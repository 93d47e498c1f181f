"""The physical-validity report of a run: how deep anything sank, how far joints left their
range and welds opened, and whether that stays within the thresholds of module.py.

The figures are worst cases over every physics step: Sim reads them from sensors MuJoCo
evaluates each step (model.py adds them), so a gait cannot hide an impact between two
control periods. A run that is not `physical` never counts as moved, and a tuning candidate
that is not physical scores as failed: no search can win by exploiting the solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from conro_mj.robot import module as mod

__all__ = ["VALIDITY_KEYS", "Validity"]


@dataclass(frozen=True)
class Validity:
    """Worst cases since the report started: penetration into the floor and between two
    segments (of different modules, or of one module), the largest excursion of a joint
    beyond its range, and the largest opening of a weld (a loop's closing dock or a dock
    latched during the run), in position and in angle."""

    max_floor_penetration_mm: float = 0.0
    max_module_penetration_mm: float = 0.0
    max_joint_overshoot_deg: float = 0.0
    max_weld_gap_mm: float = 0.0
    max_weld_angle_deg: float = 0.0

    @property
    def physical(self) -> bool:
        """Every figure within its threshold (module.py, "Physical validity")."""
        return (self.max_floor_penetration_mm <= mod.MAX_FLOOR_PENETRATION_MM
                and self.max_module_penetration_mm <= mod.MAX_MODULE_PENETRATION_MM
                and self.max_joint_overshoot_deg <= mod.MAX_JOINT_OVERSHOOT_DEG
                and self.max_weld_gap_mm <= mod.MAX_WELD_GAP_MM
                and self.max_weld_angle_deg <= mod.MAX_WELD_ANGLE_DEG)

    def worst(self, other: Validity) -> Validity:
        """The figure-by-figure worst of two reports (two stretches of one run)."""
        return Validity(*(max(a, b) for a, b in zip(self._figures(), other._figures(),
                                                    strict=True)))

    def to_json(self) -> dict:
        """The figures rounded to 1/1000 of their unit, and `physical`."""
        return {k: round(v, 3) if math.isfinite(v) else None
                for k, v in zip(_NAMES, self._figures(), strict=True)} | {
                    "physical": self.physical}

    def _figures(self) -> tuple[float, ...]:
        """The figures in field order (without asdict's deep copies: an env reads them
        at every step of a tipped episode)."""
        return tuple(getattr(self, k) for k in _NAMES)


_NAMES = tuple(f.name for f in fields(Validity))
VALIDITY_KEYS = (*_NAMES, "physical")  # the JSON keys, in order
