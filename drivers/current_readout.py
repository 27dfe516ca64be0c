"""The tunnelling current from a transimpedance amplifier whose output a DMM reads."""

from __future__ import annotations

from typing import Protocol


class Voltmeter(Protocol):
    name: str

    def read_volts(self) -> float:
        """One reading in V."""

    def close(self) -> None:
        """Release the instrument."""


class CurrentReadout:
    """A JunctionReadout: amplifier output (V) / gain (V/A) = current (A). No frequency-shift channel."""

    def __init__(self, voltmeter: Voltmeter, gain_volts_per_amp: float):
        if not gain_volts_per_amp or gain_volts_per_amp != gain_volts_per_amp:
            raise ValueError(f"the amplifier gain must be a non-zero number, got {gain_volts_per_amp!r}")
        self.voltmeter = voltmeter
        self.gain_volts_per_amp = float(gain_volts_per_amp)

    def read_current(self) -> float:
        """The tunnelling current in A."""
        return self.voltmeter.read_volts() / self.gain_volts_per_amp

    def read_frequency_shift(self) -> float | None:
        return None

    def close(self) -> None:
        self.voltmeter.close()
