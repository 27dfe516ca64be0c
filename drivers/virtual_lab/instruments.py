"""The emulated instruments: a B2900 source, a 34465A DMM and an SR570 amplifier, as the manuals describe them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from drivers import sr570
from drivers.keysight_dmm import OVERLOAD_VOLTS, RANGES_VOLTS
from drivers.virtual_lab.scpi import (
    DATA_OUT_OF_RANGE,
    ILLEGAL_VALUE,
    SUFFIX_OUT_OF_RANGE,
    CommandError,
    ScpiInstrument,
    parse_bool,
    parse_number,
)

B2900_MAX_VOLTS = 210.0
B2900_RANGES = (0.2, 2.0, 20.0, 200.0)
DMM_OVERRANGE = 1.2  # the Truevolt DMMs read up to 120 % of range


def smallest_range(volts: float, ranges) -> float:
    """The smallest instrument range that holds `volts`, as the instrument picks it; out of range is an error."""
    for r in ranges:
        if volts <= r:
            return r
    raise CommandError(DATA_OUT_OF_RANGE)


@dataclass
class SourceChannel:
    mode: str = "VOLT"
    volts: float = 0.0
    output: bool = False
    range_volts: float = 2.0
    auto_range: bool = True

    @property
    def output_volts(self) -> float:
        """What the channel puts out: its level when on, 0 V when off."""
        return self.volts if self.output else 0.0


class B2900(ScpiInstrument):
    """A B2900-family source with one or two channels; `changed` is called after any output change."""

    def __init__(self, identity: str, n_channels: int, changed: Callable[[], None]):
        super().__init__(identity)
        self.n_channels = n_channels
        self.changed = changed
        self.channels = {n: SourceChannel() for n in range(1, n_channels + 1)}
        self.route("[SOURce#]:FUNCtion:MODE", False, self._set_mode)
        self.route("[SOURce#]:FUNCtion:MODE", True, lambda n, a: self._channel(n).mode)
        self.route("[SOURce#]:VOLTage[:LEVel][:IMMediate][:AMPLitude]", False, self._set_volts)
        self.route("[SOURce#]:VOLTage[:LEVel][:IMMediate][:AMPLitude]", True, lambda n, a: f"{self._channel(n).volts:+.6E}")
        self.route("[SOURce#]:VOLTage:RANGe", False, self._set_range)
        self.route("[SOURce#]:VOLTage:RANGe", True, lambda n, a: f"{self._channel(n).range_volts:+.6E}")
        self.route("[SOURce#]:VOLTage:RANGe:AUTO", False, self._set_auto_range)
        self.route("OUTPut#[:STATe]", False, self._set_output)
        self.route("OUTPut#[:STATe]", True, lambda n, a: "1" if self._channel(n).output else "0")

    def reset(self) -> None:
        self.channels = {n: SourceChannel() for n in self.channels}
        self.changed()

    def _channel(self, suffixes: list[int]) -> SourceChannel:
        n = suffixes[0] if suffixes else 1
        if n not in self.channels:
            raise CommandError(SUFFIX_OUT_OF_RANGE)
        return self.channels[n]

    def _set_mode(self, n, arguments):
        mode = arguments.upper()
        if mode not in ("VOLT", "VOLTAGE", "CURR", "CURRENT"):
            raise CommandError(ILLEGAL_VALUE)
        self._channel(n).mode = mode[:4]

    def _set_volts(self, n, arguments):
        channel = self._channel(n)
        volts = parse_number(arguments)
        limit = B2900_MAX_VOLTS if channel.auto_range else channel.range_volts * 1.05
        if abs(volts) > limit:
            raise CommandError(DATA_OUT_OF_RANGE)
        channel.volts = volts
        self.changed()

    def _set_range(self, n, arguments):
        channel = self._channel(n)
        channel.range_volts = smallest_range(abs(parse_number(arguments)), B2900_RANGES)

    def _set_auto_range(self, n, arguments):
        self._channel(n).auto_range = parse_bool(arguments)

    def _set_output(self, n, arguments):
        self._channel(n).output = parse_bool(arguments)
        self.changed()


class Truevolt(ScpiInstrument):
    """A 34465A-like DMM measuring DC volts; `volts` gives the voltage at its input when it triggers."""

    def __init__(self, identity: str, volts: Callable[[], float]):
        super().__init__(identity)
        self.volts = volts
        self.range_volts: float | None = 10.0
        self.nplc = 10.0
        self.route("CONFigure[:VOLTage][:DC]", False, self._configure)
        self.route("[SENSe]:VOLTage[:DC]:NPLCycles", False, self._set_nplc)
        self.route("[SENSe]:VOLTage[:DC]:NPLCycles", True, lambda n, a: f"{self.nplc:+.8E}")
        self.route("[SENSe]:VOLTage[:DC]:RANGe", True, lambda n, a: f"{self.range_volts or 1000.0:+.8E}")
        self.route("READ", True, lambda n, a: self.read())

    def reset(self) -> None:
        self.range_volts, self.nplc = 10.0, 10.0

    def _configure(self, n, arguments):
        first = arguments.split(",")[0].strip().upper()
        if first in ("", "DEF", "AUTO"):
            self.range_volts = None if first == "AUTO" else 10.0
            return
        if first == "MIN" or first == "MAX":
            self.range_volts = RANGES_VOLTS[0] if first == "MIN" else RANGES_VOLTS[-1]
            return
        self.range_volts = smallest_range(abs(parse_number(first)), RANGES_VOLTS)

    def _set_nplc(self, n, arguments):
        nplc = parse_number(arguments)
        if nplc not in (0.02, 0.06, 0.2, 1.0, 10.0, 100.0):
            raise CommandError(DATA_OUT_OF_RANGE)
        self.nplc = nplc

    def read(self) -> str:
        volts = self.volts()
        full_scale = DMM_OVERRANGE * (self.range_volts if self.range_volts is not None else RANGES_VOLTS[-1])
        if abs(volts) > full_scale:
            return f"{OVERLOAD_VOLTS if volts > 0 else -OVERLOAD_VOLTS:+.8E}"
        return f"{volts:+.8E}"


class SR570Amplifier:
    """An SR570's state as its listen-only port sets it; starts at the manual's default, 1 uA/V."""

    DEFAULT_INDEX = 18

    def __init__(self):
        self.sensitivity_index = self.DEFAULT_INDEX
        self.invert = False
        self.received: list[str] = []

    @property
    def gain_volts_per_amp(self) -> float:
        """Output per input current; negative when inverted (the lab's convention)."""
        gain = 1.0 / sr570.SENSITIVITIES[self.sensitivity_index][1]
        return -gain if self.invert else gain

    def handle(self, line: str) -> None:
        self.received.append(line)
        header, _, argument = line.strip().upper().partition(" ")
        try:
            value = int(argument)
        except ValueError:
            value = None
        if header == "*RST":
            self.sensitivity_index, self.invert = self.DEFAULT_INDEX, False
        elif header == "SENS" and value is not None and 0 <= value < len(sr570.SENSITIVITIES):
            self.sensitivity_index = value
        elif header == "INVT" and value in (0, 1):
            self.invert = bool(value)
        # anything else: the SR570 has no way to complain
