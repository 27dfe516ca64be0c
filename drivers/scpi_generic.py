"""A generic SCPI voltage source and DMM, for instruments without a preset: command templates from the station.

Templates are Python format strings; `{channel}` and `{volts}` (source) and `{nplc}` and `{range}` (DMM
setup) are the only fields. The station loader checks them before anything is opened.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.errors import InstrumentError, LimitError
from drivers.keysight_dmm import is_overload
from drivers.transport import Transport, check_errors, query_float

SOURCE_FIELDS = {"set_volts": {"channel", "volts"}, "get_volts": {"channel"}, "output_on": {"channel"}, "setup": set()}
DMM_FIELDS = {"read_volts": set(), "setup": {"nplc", "range"}}


@dataclass(frozen=True)
class SourceCommands:
    """A generic source's commands."""

    set_volts: str
    """Set one channel's level, e.g. "SOUR{channel}:VOLT {volts:.6f}"."""
    get_volts: str
    """Query one channel's level, e.g. "SOUR{channel}:VOLT?"."""
    setup: tuple[str, ...] = ()
    """Sent once at connect, before any channel is used."""
    output_on: str | None = None
    """Sent per channel at connect, after its level is read, e.g. "OUTP{channel} ON"."""
    error_query: str | None = None
    """The error-queue query (e.g. "SYST:ERR?"), read after setup and after each write; None if there is none."""


@dataclass(frozen=True)
class DmmCommands:
    """A generic DMM's commands."""

    read_volts: str
    """One triggered reading in V, e.g. "READ?"."""
    setup: tuple[str, ...] = ()
    """Sent once at connect, e.g. "CONF:VOLT:DC {range}", "VOLT:DC:NPLC {nplc}"."""
    error_query: str | None = None


class GenericSource:
    """A VoltageSource speaking the station's templates."""

    def __init__(self, transport: Transport, commands: SourceCommands, channel_limits_volts: dict[str, float]):
        self.transport = transport
        self.name = transport.name
        self.commands = commands
        self.channels = tuple(channel_limits_volts)
        self._limit_volts = dict(channel_limits_volts)

    def configure(self) -> None:
        """The setup commands, then each channel's output_on; the error queue after each group."""
        for command in self.commands.setup:
            self.transport.write(command)
        self._check("; ".join(self.commands.setup))
        if self.commands.output_on:
            for channel in self.channels:
                command = self.commands.output_on.format(channel=channel)
                self.transport.write(command)
                self._check(command)

    def _check(self, after: str) -> None:
        if self.commands.error_query:
            check_errors(self.transport, after=after, query=self.commands.error_query)

    def write_voltage(self, channel: str, volts: float) -> None:
        """Set one output (only `OffsetEnvelope` calls this)."""
        if channel not in self._limit_volts:
            raise LimitError(f"{self.name}: channel {channel} is not an offset channel")
        if not math.isfinite(volts) or abs(volts) > self._limit_volts[channel] + 1e-9:
            raise LimitError(f"{self.name}: refused {volts!r} V on channel {channel}: outside its limits")
        command = self.commands.set_volts.format(channel=channel, volts=volts)
        self.transport.write(command)
        self._check(command)

    def read_voltage(self, channel: str) -> float:
        return query_float(self.transport, self.commands.get_volts.format(channel=channel))

    def close(self) -> None:
        self.transport.close()


class GenericDmm:
    """A DC voltmeter speaking the station's templates."""

    def __init__(self, transport: Transport, commands: DmmCommands, nplc: float, range_volts: float | None):
        self.transport = transport
        self.name = transport.name
        self.commands = commands
        self.nplc = nplc
        self.range_volts = range_volts

    def configure(self) -> None:
        setup = [c.format(nplc=f"{self.nplc:g}", range="AUTO" if self.range_volts is None else f"{self.range_volts:g}")
                 for c in self.commands.setup]
        for command in setup:
            self.transport.write(command)
        if self.commands.error_query:
            check_errors(self.transport, after="; ".join(setup), query=self.commands.error_query)

    def read_volts(self) -> float:
        volts = query_float(self.transport, self.commands.read_volts)
        if is_overload(volts):
            raise InstrumentError(
                f"{self.name}: amplifier overload ({self.commands.read_volts} returned {volts:+.4g}); "
                "retract the tip and check the junction, the gain and the DMM range"
            )
        return volts

    def close(self) -> None:
        self.transport.close()
