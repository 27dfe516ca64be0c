"""Keysight B2900 family (B2901/B2902/B2911/B2912/B2961/B2962, A and B) as the piezo-offset setpoint source (in V).

Commands from the B2900 SCPI command reference. Each channel used for an offset is put in voltage
mode on a fixed range that covers its limits (an auto-range change glitches the output), and its
output is switched on at 0 V if it was off. Outputs are left on at connect's end and at close: an
output switched off at a non-zero offset would jump, and one switched off at 0 V gains nothing.
"""

from __future__ import annotations

import logging
import math
import re
from typing import TYPE_CHECKING, Mapping, Sequence

from drivers.errors import InstrumentError, LimitError
from drivers.registry import SourceDriver
from drivers.transport import Transport, check_errors, query_float
from drivers.units import VOLTS

if TYPE_CHECKING:
    from drivers.station import AxisConfig, InstrumentConfig

log = logging.getLogger(__name__)

# SCPI, with <n> the channel number.
MODE_QUERY = ":SOUR{n}:FUNC:MODE?"       # -> VOLT | CURR
MODE_VOLTAGE = ":SOUR{n}:FUNC:MODE VOLT"  # source voltage
RANGE_AUTO_OFF = ":SOUR{n}:VOLT:RANG:AUTO OFF"
RANGE_SET = ":SOUR{n}:VOLT:RANG {volts:g}"  # fixed voltage range, V
VOLTS_SET = ":SOUR{n}:VOLT {volts:.6E}"  # immediate voltage level, V (7 significant digits, NR3)
VOLTS_QUERY = ":SOUR{n}:VOLT?"
OUTPUT_QUERY = ":OUTP{n}?"               # -> 0 | 1
OUTPUT_ON = ":OUTP{n} ON"
CLEAR_STATUS = "*CLS"                     # empties the error queue, so errors seen later are ours

VOLTAGE_RANGES_VOLTS = (0.2, 2.0, 20.0, 200.0)
"""The source ranges; the smallest one covering a channel's limits is used."""
CHANNELS_MAX = 2
"""B29x1 models have one channel, B29x2 models two."""

_MODEL = re.compile(r"B29[0-9]([12])[AB]?", re.IGNORECASE)


def channels_of_model(identity: str) -> int | None:
    """The number of channels of the B2900 model named in an *IDN? reply, or None if it names none."""
    match = _MODEL.search(identity)
    return int(match.group(1)) if match else None


def range_for(limit_volts: float) -> float:
    """The smallest source range that covers +-limit_volts; ValueError above the largest."""
    for volts in VOLTAGE_RANGES_VOLTS:
        if limit_volts <= volts:
            return volts
    raise ValueError(f"{limit_volts:g} V is beyond the B2900's largest range, {VOLTAGE_RANGES_VOLTS[-1]:g} V")


def _on(reply: str) -> bool:
    return reply.strip().upper() in ("1", "ON")


class B2900Source:
    """The SetpointSource of one B2900, in V: channels are the station's channel numbers, as strings."""

    unit = "V"

    def __init__(
        self,
        transport: Transport,
        channel_limits_volts: Mapping[str, float],
        identity: str = "",
        confirm_writes: bool = True,
    ):
        """`channel_limits_volts` maps each channel used ("1", "2") to the largest |V| its limits allow.

        `confirm_writes`: read the error queue after every voltage write, so that a refused write is
        reported at once and the next write leaves only after the instrument has taken this one.
        """
        self.transport = transport
        self.name = transport.name
        self.channels = tuple(str(ch) for ch in channel_limits_volts)
        self.confirm_writes = confirm_writes
        count = channels_of_model(identity) or CHANNELS_MAX
        self._range_volts: dict[str, float] = {}
        for channel, limit in channel_limits_volts.items():
            if not channel.isdigit() or not 1 <= int(channel) <= count:
                raise InstrumentError(f"{self.name}: has no channel {channel} (it has {count}); fix the station file")
            self._range_volts[channel] = range_for(abs(limit))

    def configure(self) -> None:
        """Voltage mode on a fixed range, output on at 0 V where it was off; then the error queue."""
        self.transport.write(CLEAR_STATUS)
        for channel in self.channels:
            n = int(channel)
            output_on = _on(self.transport.query(OUTPUT_QUERY.format(n=n)))
            mode = self.transport.query(MODE_QUERY.format(n=n)).strip().upper()
            if output_on and not mode.startswith("VOLT"):
                raise InstrumentError(
                    f"{self.name}: channel {channel} is on in {mode} mode; switch it off by hand before connecting"
                )
            if not output_on:
                # The one voltage write outside the envelope: 0 V to an output that is off moves nothing.
                self.transport.write(MODE_VOLTAGE.format(n=n))
                self.transport.write(RANGE_AUTO_OFF.format(n=n))
                self.transport.write(RANGE_SET.format(n=n, volts=self._range_volts[channel]))
                self.transport.write(VOLTS_SET.format(n=n, volts=0.0))
                self.transport.write(OUTPUT_ON.format(n=n))
            # Already on in voltage mode (a previous run): nothing is changed; the envelope reads the
            # level and refuses to connect if it is outside the limits.
            check_errors(self.transport, after=f"the configuration of channel {channel}")
            log.info("%s: channel %s ready (output was %s)", self.name, channel, "on" if output_on else "off")

    def write_setpoint(self, channel: str, volts: float, confirm: bool = True) -> None:
        """Set one output (only `OffsetEnvelope` calls this); refused here too outside the channel's range.

        `confirm=False`: the write alone, without the error query (see SetpointSource.write_setpoint).
        """
        if channel not in self._range_volts:
            raise LimitError(f"{self.name}: channel {channel} is not an offset channel")
        if not math.isfinite(volts) or abs(volts) > self._range_volts[channel]:
            raise LimitError(f"{self.name}: refused {volts!r} V on channel {channel}: outside its range")
        command = VOLTS_SET.format(n=int(channel), volts=volts)
        self.transport.write(command)
        if confirm and self.confirm_writes:
            check_errors(self.transport, after=command)

    def read_setpoint(self, channel: str) -> float:
        """The output's setpoint in V."""
        return query_float(self.transport, VOLTS_QUERY.format(n=int(channel)))

    def close(self) -> None:
        """Release the connection; the outputs stay on at their level (0 V after return to zero)."""
        self.transport.close()


def open_source(transport: Transport, config: InstrumentConfig, axes: Sequence[AxisConfig], identity: str) -> B2900Source:
    """The B2900 on `transport` for the axes it carries, configured: each channel on a range covering its limits."""
    source = B2900Source(transport, {a.channel: a.limits.largest_level for a in axes}, identity)
    source.configure()
    return source


DRIVERS = (
    SourceDriver("keysight_b2900", VOLTS, open_source, label="B2900",
                 channel_numbers=tuple(range(1, CHANNELS_MAX + 1)), largest_level=VOLTAGE_RANGES_VOLTS[-1]),
)
"""Registered in drivers/registry.py: `driver: keysight_b2900` in the station file."""
