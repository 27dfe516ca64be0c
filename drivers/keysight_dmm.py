"""Keysight 34465A / 34461A (and 34470A) DMM reading the current amplifier's output voltage.

Commands from the Truevolt series programming reference. DC volts on a fixed range (or auto range)
at a chosen integration time in power-line cycles; each `READ?` triggers and returns one reading.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from drivers.errors import InstrumentError
from drivers.registry import DmmDriver
from drivers.transport import Transport, check_errors, query_float

if TYPE_CHECKING:
    from drivers.station import InstrumentConfig, ReadoutConfig

log = logging.getLogger(__name__)

CLEAR_STATUS = "*CLS"
CONFIGURE_DC_VOLTS = "CONF:VOLT:DC {range}"  # range in V, or AUTO; also sets trigger count 1, source IMM
SET_NPLC = "VOLT:DC:NPLC {nplc:g}"
READ = "READ?"  # INIT + FETCh?: one triggered reading, V

RANGES_VOLTS = (0.1, 1.0, 10.0, 100.0, 1000.0)
"""The DC voltage ranges; None in the station means AUTO."""
NPLC_BY_MODEL = {
    "34461A": (0.02, 0.2, 1.0, 10.0, 100.0),
    "34465A": (0.02, 0.06, 0.2, 1.0, 10.0, 100.0),  # 0.001-0.006 need the DIG option: not offered
    "34470A": (0.02, 0.06, 0.2, 1.0, 10.0, 100.0),
}
NPLC_CHOICES = tuple(sorted({n for choices in NPLC_BY_MODEL.values() for n in choices}))
OVERLOAD_VOLTS = 9.9e37
"""The reading the DMM returns (with either sign) for an overloaded input."""


def is_overload(volts: float) -> bool:
    """Is this the DMM's overload reading (+-9.9E+37), or not a number at all?"""
    return not math.isfinite(volts) or abs(volts) >= 0.99 * OVERLOAD_VOLTS


class KeysightDmm:
    """One Truevolt DMM as a DC voltmeter."""

    def __init__(self, transport: Transport, nplc: float, range_volts: float | None, identity: str = ""):
        self.transport = transport
        self.name = transport.name
        model = next((m for m in NPLC_BY_MODEL if m in identity.upper()), None)
        allowed = NPLC_BY_MODEL[model] if model else NPLC_CHOICES
        if nplc not in allowed:
            raise InstrumentError(
                f"{self.name}: NPLC {nplc:g} is not offered by the {model or 'DMM'} "
                f"(choose one of {', '.join(f'{n:g}' for n in allowed)}); fix current_readout.nplc"
            )
        if range_volts is not None and range_volts not in RANGES_VOLTS:
            raise InstrumentError(f"{self.name}: no {range_volts:g} V range; fix current_readout.range_volts")
        self.nplc = nplc
        self.range_volts = range_volts

    def configure(self) -> None:
        """DC volts at the configured range and NPLC, then the error queue."""
        commands = [
            CLEAR_STATUS,
            CONFIGURE_DC_VOLTS.format(range="AUTO" if self.range_volts is None else f"{self.range_volts:g}"),
            SET_NPLC.format(nplc=self.nplc),
        ]
        for command in commands:
            self.transport.write(command)
        check_errors(self.transport, after="; ".join(commands[1:]))

    def read_volts(self) -> float:
        """One reading in V; an overloaded input is an InstrumentError."""
        volts = query_float(self.transport, READ)
        if is_overload(volts):
            raise InstrumentError(
                f"{self.name}: amplifier overload ({READ} returned {volts:+.4g}): the amplifier output is beyond "
                "the DMM range; the current is too large for the amplifier's sensitivity. Retract the tip and "
                "check the junction, the gain and current_readout.range_volts"
            )
        return volts

    def close(self) -> None:
        self.transport.close()


def open_dmm(transport: Transport, config: InstrumentConfig, readout: ReadoutConfig, identity: str) -> KeysightDmm:
    """The Truevolt on `transport`, configured at the readout's range and NPLC (refused if its model lacks them)."""
    dmm = KeysightDmm(transport, readout.nplc, readout.range_volts, identity)
    dmm.configure()
    return dmm


DRIVERS = (
    DmmDriver("keysight_dmm", open_dmm, read_query=lambda config: READ, nplc_choices=NPLC_CHOICES,
              ranges_volts=RANGES_VOLTS),
)
"""Registered in drivers/registry.py: `driver: keysight_dmm` in the station file."""
