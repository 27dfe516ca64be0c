"""Rupture and success detection from the junction readings: the same code for simulated and real instruments.

Rupture: the current falls by more than the calibrated factor from its level before the step (the
paper: "the tunneling current drops by at least an order of magnitude"). Success: z >= 14 Å with the
bond intact (the molecule is 11.5 Å long).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from drivers.task import SUCCESS_HEIGHT_ANGSTROM, StepOutcome  # the task's outcomes, also as detection.StepOutcome

DEFAULT_RUPTURE_FACTOR = 10.0
DEFAULT_SUCCESS_HEIGHT_ANGSTROM = SUCCESS_HEIGHT_ANGSTROM
"""The task's success height; `calibrate` may set a tip's own."""

RUPTURE_FACTOR_RANGE = (2.0, 1000.0)
"""A drop factor, so above 1; and within these bounds. Below 2 a drop is within a few standard deviations of
a bonded junction's own noise (about 10 %, log-normal) and of its decay over one 0.1 Å step, so noise
would end episodes as ruptures; `calibrate` never gives less than the default 10. A rupture drops
the current by one to about three orders of magnitude (the paper: at least one; the simulated
junction: two), and `calibrate` gives at most about 290 (noise 0.5, beyond which it refuses): a
factor above 1000 would miss real ruptures and let episodes run on as if the bond held."""
SUCCESS_HEIGHT_RANGE_ANGSTROM = (1.0, 50.0)
"""The molecule is 11.5 Å long and the paper's success height 14 Å; beyond 50 Å no junction current is left."""
MAX_BASELINE_CURRENT_AMPS = 1.0
"""Far above any tunnelling current (nA); a bound that only refuses nonsense."""
MAX_NOISE_FRACTION = 0.5
"""`calibrate` refuses a junction noisier than this."""


@dataclass(frozen=True)
class Calibration:
    """A tip's calibration; without one, the defaults apply."""

    rupture_factor: float = DEFAULT_RUPTURE_FACTOR
    """A step whose current falls by more than this factor is a rupture (RUPTURE_FACTOR_RANGE)."""
    success_height_angstrom: float = DEFAULT_SUCCESS_HEIGHT_ANGSTROM
    """z at or above which an intact bond is a success."""
    baseline_current_amps: float | None = None
    """The bonded current at the origin; APPROACH waits for the current to be back near it."""
    noise_fraction: float | None = None
    """Relative standard deviation of the bonded current at the origin."""
    measured_at: str | None = None
    """When `nanofab calibrate` measured it (ISO time), or None for the defaults."""

    def __post_init__(self) -> None:
        low, high = RUPTURE_FACTOR_RANGE
        _check("rupture_factor", self.rupture_factor, low, high,
               "a drop factor: a rupture is a drop of the current by more than it")
        low, high = SUCCESS_HEIGHT_RANGE_ANGSTROM
        _check("success_height_angstrom", self.success_height_angstrom, low, high, "in Å")
        if self.baseline_current_amps is not None:
            _check("baseline_current_amps", self.baseline_current_amps, 0.0, MAX_BASELINE_CURRENT_AMPS,
                   "the bonded current in A", low_open=True)
        if self.noise_fraction is not None:
            _check("noise_fraction", self.noise_fraction, 0.0, MAX_NOISE_FRACTION, "a relative standard deviation")
        if self.measured_at is not None and not isinstance(self.measured_at, str):
            raise ValueError(f"measured_at: must be a time (text), found {self.measured_at!r}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Calibration":
        """The calibration a file holds; ValueError 'FIELD: problem' for an unknown field or a bad value.

        Missing fields take the defaults; an unknown one is refused (a misspelt `rupture_factor` would
        otherwise leave the default in force without a word)."""
        if not isinstance(data, dict):
            raise ValueError(f"must be a mapping of field: value, found {data!r:.40}")
        names = list(cls.__dataclass_fields__)
        for key in data:
            if key not in names:
                raise ValueError(f"{key}: not a field of a calibration (the fields are {', '.join(names)})")
        return cls(**data)

    def bonded_at_origin(self, current_amps: float, reference_amps: float | None = None) -> bool:
        """Is the bond there, judged by the current at the origin against the bonded level?

        The bonded level is the calibrated baseline, else `reference_amps` (a reading known to be bonded).
        Within a factor sqrt(rupture_factor) of it counts as bonded: far above the ruptured level.
        """
        level = self.baseline_current_amps if self.baseline_current_amps is not None else reference_amps
        if level is None:
            return current_amps > 0
        return current_amps >= level / self.rupture_factor**0.5


def _check(name: str, value: Any, low: float, high: float, meaning: str, low_open: bool = False) -> None:
    """ValueError 'NAME: ...' unless value is a finite number within [low, high] ((low, high] if low_open)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number ({meaning}), found {value!r:.40}")
    if value < low or value > high or (low_open and value == low):
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise ValueError(f"{name}: must lie in {interval} ({meaning}), found {value:g}")


def classify_step(current_before_amps: float, current_after_amps: float, z_angstrom: float, calibration: Calibration) -> StepOutcome:
    """Classify one step of an episode from the current before and after it and the new height."""
    if current_after_amps * calibration.rupture_factor < current_before_amps:
        return StepOutcome.RUPTURE
    if z_angstrom >= calibration.success_height_angstrom - 1e-9:
        return StepOutcome.SUCCESS
    return StepOutcome.CONTINUE
