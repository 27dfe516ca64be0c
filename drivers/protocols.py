"""The small device contracts everything above `drivers/` programs against (bluesky-style Protocols).

A microscope is a positioner (tip offset in Å relative to the bonding origin) and a junction readout
(tunnelling current in A). The simulated microscope and the VISA instruments both satisfy them, and
nothing above `drivers/factory.py` knows which it has. Below them, the positioner writes through the
safety envelope to a setpoint source (V for a voltage source, or a controller's own unit of length).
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
class SetpointSource(Protocol):
    """A multi-channel source of setpoints in one unit: what the safety envelope writes the offsets to.

    A voltage source whose outputs are added to the piezo voltages takes volts (`unit` "V"); a
    controller that positions the tip itself would take metres ("m") or Å ("Å"). Every level written,
    read and limited is in `unit`, and 0 on every channel is the origin.
    """

    channels: tuple[str, ...]
    unit: str
    """The unit of every setpoint, as the envelope's messages write it ("V", "m", "Å")."""

    def write_setpoint(self, channel: str, level: float, confirm: bool = True) -> None:
        """Set one channel. Only `drivers.safety.OffsetEnvelope` calls this.

        `confirm=False` sends the write alone, with no query (no error queue, no readback): the
        envelope's last resort to ramp an instrument to zero that no longer answers, or garbles.
        """

    def read_setpoint(self, channel: str) -> float:
        """The channel's present setpoint, in `unit`."""

    def close(self) -> None:
        """Release the instrument."""


@runtime_checkable
class Microscope(Protocol):
    """What the lift engine and `calibrate` use of a microscope: a positioner, a readout, and what it is.

    `drivers/factory.py` opens one (`ConnectedMicroscope`, simulated or real) and closes it; the code
    that runs on it sees only these members.
    """

    positioner: Positioner
    readout: JunctionReadout
    description: str
    """What it is, for the run's record: the simulated tip, or the station and its instruments."""

    def tip_changes(self) -> list[dict]:
        """The changes of the apex since the last call that the microscope knows of: only a simulated one does."""

