"""The small device contracts everything above `drivers/` programs against (bluesky-style Protocols).

A microscope is a positioner (tip offset in Å relative to the bonding origin) and a junction readout
(tunnelling current in A). The simulated microscope and the VISA instruments both satisfy them, and
nothing above `drivers/factory.py` knows which it has.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

Position = tuple[float, float, float]
"""A tip offset (x, y, z) in Å relative to the origin where tip and molecule bond."""


@runtime_checkable
class Positioner(Protocol):
    """Moves the tip offset to an absolute position and reports where it is."""

    def move_to(self, position_angstrom: Position) -> None:
        """Move to `position_angstrom`; returns once the tip has arrived and settled.

        Raises `drivers.errors.LimitError` before anything is written when the move would leave the
        configured limits.
        """

    def position(self) -> Position:
        """Where the tip offset is now, in Å."""

    def return_to_origin(self) -> None:
        """Ramp the offsets back to zero within the configured steps (the safe state)."""

    def read_back(self) -> Position:
        """The position the instrument reports (its setpoints read back), in Å."""


@runtime_checkable
class JunctionReadout(Protocol):
    """Reads the junction: the tunnelling current, and the frequency shift where there is one."""

    def read_current(self) -> float:
        """The tunnelling current in A."""

    def read_frequency_shift(self) -> float | None:
        """The frequency shift Δf in Hz, or None where the instrument has no such channel."""


@runtime_checkable
class VoltageSource(Protocol):
    """A multi-channel DC voltage source whose outputs are added to the piezo voltages."""

    channels: tuple[str, ...]

    def write_voltage(self, channel: str, volts: float, confirm: bool = True) -> None:
        """Set one output. Only `drivers.safety.OffsetEnvelope` calls this.

        `confirm=False` sends the write alone, with no query (no error queue, no readback): the
        envelope's last resort to ramp an instrument to zero that no longer answers, or garbles.
        """

    def read_voltage(self, channel: str) -> float:
        """The output's present setpoint in V."""

    def close(self) -> None:
        """Release the instrument."""
