"""A generic SCPI voltage source and DMM, for instruments without a preset: command templates from the station.

Templates are Python format strings; `{channel}` and `{volts}` (source) and `{nplc}` and `{range}` (DMM
setup) are the only fields. The station loader checks them before anything is opened.

The envelope checks a number, but a generic source sends text: `{volts:.1f}` would send 0.1 V jumps
for 0.01 V steps, `{volts:.6f}E3` a thousand times the level checked. So the text of every level is read
back as an instrument would read it (`render_set_volts`) and must match the level checked within the
channel's resolution (`ChannelLimits.resolution`, 1/1000 of its max step): the station loader
checks it over the channel's whole range, and `GenericSource.write_setpoint` again before every write.
"""

from __future__ import annotations

import functools
import math
import re
import string
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterator, Mapping, Sequence

from drivers.errors import InstrumentError, LimitError
from drivers.keysight_dmm import is_overload
from drivers.registry import DmmDriver, SourceDriver, Templates
from drivers.safety import RESOLUTION_PER_STEP, ChannelLimits
from drivers.transport import Transport, check_errors, query_float
from drivers.units import VOLTS

if TYPE_CHECKING:
    from drivers.station import AxisConfig, InstrumentConfig, ReadoutConfig

SOURCE_FIELDS = {"set_volts": {"channel", "volts"}, "get_volts": {"channel"}, "output_on": {"channel"}, "setup": set()}
DMM_FIELDS = {"read_volts": set(), "setup": {"nplc", "range"}}

_SCPI_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
"""A decimal numeric program element (IEEE 488.2 NRf): what an instrument reads as one number."""
_DIGITS = "0123456789."
_NUMBER_CHARS = _DIGITS + "+-eE"
_SCPI_MULTIPLIERS = {"EX": 1e18, "PE": 1e15, "T": 1e12, "G": 1e9, "MA": 1e6, "K": 1e3,
                     "M": 1e-3, "U": 1e-6, "N": 1e-9, "P": 1e-12, "F": 1e-15, "A": 1e-18}
"""IEEE 488.2 suffix multipliers: `0.5 MV` is 0.5 mV to a SCPI instrument."""


def render_set_volts(template: str, channel: str, volts: float) -> tuple[str, float]:
    """The command `template` sends for `volts` on `channel`, and the level in V an instrument reads in it.

    The number is found where the one `{volts}` field put it, together with any literal text next to it
    that continues it (digits before it, an exponent after it) and a unit suffix after it, so that
    `{volts:.6f}E3` reads as 1000 times `volts` and `1{volts}` as another number. ValueError, with the
    reason, when the text holds no such number.
    """
    pieces: list[str] = []
    span = None
    try:
        for literal, field, is_volts in _fields(template):
            pieces.append(literal)
            if field is None:
                continue
            text = field.format(channel=channel, volts=volts)
            if is_volts:
                start = sum(len(piece) for piece in pieces)
                span = (start, start + len(text))
            pieces.append(text)
    except (ValueError, TypeError, KeyError, IndexError, AttributeError) as exc:
        raise ValueError(f"not a valid template ({exc})") from None
    if span is None:
        raise ValueError("has no {volts} field: it would send the same text for every level")
    command = "".join(pieces)
    return command, _level_in(command, *span)


@functools.lru_cache(maxsize=64)
def _fields(template: str) -> tuple[tuple[str, str | None, bool], ...]:
    """A template as (literal text, the field after it as a template of its own or None, is it {volts})."""
    pieces, volts_fields = [], 0
    try:
        parsed = list(string.Formatter().parse(template))
    except ValueError as exc:
        raise ValueError(f"not a valid template ({exc})") from None
    for literal, name, spec, conversion in parsed:
        field = None if name is None else (
            "{" + name + ("!" + conversion if conversion else "") + (":" + spec if spec else "") + "}")
        volts_fields += name == "volts"
        pieces.append((literal, field, name == "volts"))
    if volts_fields > 1:
        raise ValueError("{volts} appears more than once")
    return tuple(pieces)


def _level_in(command: str, start: int, end: int) -> float:
    while start < end and command[start].isspace():  # the field's own padding
        start += 1
    while end > start and command[end - 1].isspace():
        end -= 1
    left = start
    while left > 0 and (command[left - 1] in "0123456789.+-"
                        or (command[left - 1] in "eE" and left > 1 and command[left - 2] in _DIGITS)):
        left -= 1
    right = end
    while right < len(command) and command[right] in _NUMBER_CHARS:
        right += 1
    number = command[left:right]
    if not _SCPI_NUMBER.fullmatch(number):
        raise ValueError(f"sends {command!r}, where the level is the text {number!r}, which is not a number")
    after = command[right:].lstrip(" \t")
    suffix = re.match(r"[A-Za-z]*", after).group(0).upper()
    scale = 1.0
    if suffix.endswith("V") and suffix[:-1] in _SCPI_MULTIPLIERS:
        scale = _SCPI_MULTIPLIERS[suffix[:-1]]
    elif suffix in _SCPI_MULTIPLIERS:
        raise ValueError(f"sends {command!r}, where {suffix!r} after the number reads as a unit or multiplier")
    return float(number) * scale


def levels_to_check(min_volts: float, max_volts: float, max_step_volts: float, count: int = 400) -> Iterator[float]:
    """Levels a channel may be sent, for checking a template: the limits, zero, tiny values, values near
    each multiple of the max step up to a few, and `count` levels spread over the whole range."""
    specials = [0.0, min_volts, max_volts]
    for k in (1, 2, 3, 10):
        for fraction in (1.0, 0.5, 1 / 3, 1 - 1e-6, 1 + 1e-6):
            specials += [k * max_step_volts * fraction, -k * max_step_volts * fraction]
    for limit, inward in ((min_volts, 1.0), (max_volts, -1.0)):
        specials += [limit + inward * max_step_volts * f for f in (0.5, 1 / 3, 1.0, 1e-6)]
    for tiny in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-9, 1e-12):
        specials += [tiny, -tiny]
    yield from (v for v in specials if min_volts <= v <= max_volts)
    golden = (math.sqrt(5) - 1) / 2  # spread evenly, but off any round grid a format might happen to fit
    width = max_volts - min_volts
    for i in range(count + 1):
        yield min_volts + width * i / count
        yield min_volts + width * ((i * golden) % 1.0)


def set_volts_problem(template: str, channel: str, limits: ChannelLimits) -> str | None:
    """Why `template` cannot carry this channel's levels (the first level it would send wrongly), or None."""
    resolution = limits.resolution
    for volts in levels_to_check(limits.minimum, limits.maximum, limits.max_step):
        try:
            command, sent = render_set_volts(template, channel, volts)
        except ValueError as exc:
            return f"{exc} (for {volts:+.9g} V on channel {channel})"
        if not abs(sent - volts) <= resolution:
            return (f"sends {command!r} for {volts:+.9g} V on channel {channel}, which reads as {sent:+.9g} V: "
                    f"off by more than the channel's resolution, {resolution:.3g} V ({RESOLUTION_PER_STEP:g} of "
                    "max_step_volts); give {volts} enough digits (e.g. {volts:.6f}) and no text that changes the number")
    return None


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
    """A SetpointSource in V speaking the station's templates."""

    unit = "V"

    def __init__(self, transport: Transport, commands: SourceCommands, channel_limits_volts: Mapping[str, float],
                 resolution_volts: Mapping[str, float]):
        """`channel_limits_volts`: the largest |V| each channel may be sent; `resolution_volts`: how far the
        level read back from a command's text may be from the level asked (ChannelLimits.resolution)."""
        self.transport = transport
        self.name = transport.name
        self.commands = commands
        self.channels = tuple(channel_limits_volts)
        self._limit_volts = dict(channel_limits_volts)
        self._resolution_volts = {channel: resolution_volts[channel] for channel in self.channels}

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

    def write_setpoint(self, channel: str, volts: float, confirm: bool = True) -> None:
        """Set one output (only `OffsetEnvelope` calls this), once the text sent is known to say `volts`.

        LimitError, nothing sent, when the level is outside the channel's limits or the command's text
        reads as another level. `confirm=False`: no error query after it (SetpointSource.write_setpoint).
        """
        if channel not in self._limit_volts:
            raise LimitError(f"{self.name}: channel {channel} is not an offset channel")
        limit = self._limit_volts[channel] + 1e-9
        if not math.isfinite(volts) or abs(volts) > limit:
            raise LimitError(f"{self.name}: refused {volts!r} V on channel {channel}: outside its limits")
        try:
            command, sent = render_set_volts(self.commands.set_volts, channel, volts)
        except ValueError as exc:
            raise LimitError(f"{self.name}: refused {volts:+.9g} V on channel {channel}: set_volts {exc}; "
                             "nothing was sent") from None
        resolution = self._resolution_volts[channel]
        if not (abs(sent - volts) <= resolution and abs(sent) <= limit + resolution):
            raise LimitError(f"{self.name}: refused to send {command!r} for {volts:+.9g} V on channel {channel}: "
                             f"it reads as {sent:+.9g} V, off by more than {resolution:.3g} V; nothing was sent")
        self.transport.write(command)
        if confirm:
            self._check(command)

    def read_setpoint(self, channel: str) -> float:
        """The output's setpoint in V, by the get_volts template."""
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


def open_source(transport: Transport, config: InstrumentConfig, axes: Sequence[AxisConfig], identity: str) -> GenericSource:
    """The generic source on `transport` for the axes it carries, configured by its templates."""
    source = GenericSource(transport, config.commands, {a.channel: a.limits.largest_level for a in axes},
                           {a.channel: a.limits.resolution for a in axes})
    source.configure()
    return source


def open_dmm(transport: Transport, config: InstrumentConfig, readout: ReadoutConfig, identity: str) -> GenericDmm:
    """The generic DMM on `transport`, configured by its setup templates at the readout's range and NPLC."""
    dmm = GenericDmm(transport, config.commands, readout.nplc, readout.range_volts)
    dmm.configure()
    return dmm


def _set_volts_check(config: InstrumentConfig, channel: str, limits: ChannelLimits) -> tuple[str, str] | None:
    reason = set_volts_problem(config.commands.set_volts, channel, limits)
    return None if reason is None else ("commands.set_volts", reason)


_NO_FIELDS: frozenset[str] = frozenset()
DRIVERS = (
    SourceDriver(
        "generic_scpi_source", VOLTS, open_source,
        templates=Templates({**{k: frozenset(v) for k, v in SOURCE_FIELDS.items()}, "error_query": _NO_FIELDS},
                            required=("set_volts", "get_volts"), build=SourceCommands),
        check_axis=_set_volts_check,
    ),
    DmmDriver(
        "generic_scpi_dmm", open_dmm, read_query=lambda config: config.commands.read_volts,
        templates=Templates({**{k: frozenset(v) for k, v in DMM_FIELDS.items()}, "error_query": _NO_FIELDS},
                            required=("read_volts",), build=DmmCommands),
    ),
)
"""Registered in drivers/registry.py: `driver: generic_scpi_source` and `driver: generic_scpi_dmm`."""
