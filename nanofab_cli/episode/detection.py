"""Rupture and success detection from the junction readings: the same code for simulated and real instruments.

Rupture: the current falls by more than the calibrated factor from its level before the step (the
paper: "the tunneling current drops by at least an order of magnitude"). Success: z >= 14 Å with the
bond intact (the molecule is 11.5 Å long).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import Enum
from typing import Any

DEFAULT_RUPTURE_FACTOR = 10.0
DEFAULT_SUCCESS_HEIGHT_ANGSTROM = 14.0


@dataclass(frozen=True)
class Calibration:
    """A tip's calibration; without one, the defaults apply."""

    rupture_factor: float = DEFAULT_RUPTURE_FACTOR
    """A step whose current falls by more than this factor is a rupture."""
    success_height_angstrom: float = DEFAULT_SUCCESS_HEIGHT_ANGSTROM
    """z at or above which an intact bond is a success."""
    baseline_current_amps: float | None = None
    """The bonded current at the origin; APPROACH waits for the current to be back near it."""
    noise_fraction: float | None = None
    """Relative standard deviation of the bonded current at the origin."""
    measured_at: str | None = None
    """When `nanofab calibrate` measured it (ISO time), or None for the defaults."""

    def __post_init__(self) -> None:
        if not self.rupture_factor > 1.0:
            raise ValueError(f"rupture_factor must exceed 1, got {self.rupture_factor}")
        if not self.success_height_angstrom > 0:
            raise ValueError(f"success_height_angstrom must be positive, got {self.success_height_angstrom}")
        if self.baseline_current_amps is not None and not self.baseline_current_amps > 0:
            raise ValueError("baseline_current_amps must be positive")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Calibration":
        return cls(**{k: data[k] for k in cls.__dataclass_fields__ if k in data})

    def bonded_at_origin(self, current_amps: float, reference_amps: float | None = None) -> bool:
        """Is the bond there, judged by the current at the origin against the bonded level?

        The bonded level is the calibrated baseline, else `reference_amps` (a reading known to be bonded).
        Within a factor sqrt(rupture_factor) of it counts as bonded: far above the ruptured level.
        """
        level = self.baseline_current_amps if self.baseline_current_amps is not None else reference_amps
        if level is None:
            return current_amps > 0
        return current_amps >= level / self.rupture_factor**0.5


class StepOutcome(str, Enum):
    CONTINUE = "continue"
    RUPTURE = "rupture"
    SUCCESS = "success"


def classify_step(current_before_amps: float, current_after_amps: float, z_angstrom: float, calibration: Calibration) -> StepOutcome:
    """Classify one step of an episode from the current before and after it and the new height."""
    if current_after_amps * calibration.rupture_factor < current_before_amps:
        return StepOutcome.RUPTURE
    if z_angstrom >= calibration.success_height_angstrom - 1e-9:
        return StepOutcome.SUCCESS
    return StepOutcome.CONTINUE
