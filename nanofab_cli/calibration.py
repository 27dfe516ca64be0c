"""nanofab calibrate: the tip's bonded current at the origin, its noise, and its rupture threshold."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from drivers.protocols import Microscope
from nanofab_cli.episode.detection import DEFAULT_RUPTURE_FACTOR, Calibration
from nanofab_cli.store import now_iso

READBACK_POSITIONS = ((0.3, 0.0, 0.1), (0.0, 0.3, 0.2), (-0.3, -0.3, 0.5))
READBACK_TOLERANCE_ANGSTROM = 0.01
NOISE_MARGIN_SIGMAS = 8.0


class CalibrationError(RuntimeError):
    """The junction or the positioner does not behave well enough to calibrate; says what to check."""


@dataclass(frozen=True)
class CalibrationReport:
    calibration: Calibration
    readings: int
    readback_error_angstrom: float
    description: str


def rupture_factor_for(noise_fraction: float) -> float:
    """The default factor, raised where the noise could fake a drop: a drop must exceed 8 sigma of two readings."""
    return max(DEFAULT_RUPTURE_FACTOR, math.exp(NOISE_MARGIN_SIGMAS * math.sqrt(2.0) * noise_fraction))


def measure(microscope: Microscope, readings: int = 200, checkpoint: Callable[[], None] = lambda: None
            ) -> CalibrationReport:
    """Zero the offsets, read the bonded current at the origin `readings` times, check setpoints read back.

    `checkpoint` is called after every reading and every move, where stopping is safe (never in the
    middle of a move or of an instrument's reply); it raises to stop, and the offsets go back to zero.
    """
    positioner, readout = microscope.positioner, microscope.readout
    positioner.return_to_origin()
    currents = np.empty(readings)
    for i in range(readings):
        currents[i] = readout.read_current()
        checkpoint()
    if not np.all(np.isfinite(currents)) or np.any(currents <= 0):
        raise CalibrationError("the current at the origin is not positive; check the bias, the amplifier and the bond")
    baseline = float(np.median(currents))
    noise = float(np.std(np.log(currents)))
    if noise > 0.5:
        raise CalibrationError(f"the current at the origin varies by {noise:.0%}; is the molecule bonded and the tip stable?")
    worst = 0.0
    try:
        for target in READBACK_POSITIONS:
            positioner.move_to(target)
            back = positioner.read_back()
            worst = max(worst, max(abs(a - b) for a, b in zip(target, back)))
            checkpoint()
    finally:
        positioner.return_to_origin()
    if worst > READBACK_TOLERANCE_ANGSTROM:
        raise CalibrationError(f"the offsets read back up to {worst:.3g} Å away from their setpoints; "
                               "check the source channels and the Å-per-volt calibration")
    calibration = Calibration(rupture_factor=rupture_factor_for(noise), baseline_current_amps=baseline,
                              noise_fraction=noise, measured_at=now_iso())
    return CalibrationReport(calibration, readings, worst, microscope.description)
