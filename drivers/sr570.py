"""Stanford Research SR570 current preamplifier: sensitivity set over its listen-only RS-232 port.

The SR570 never answers (9600 baud, 8 data bits, no parity, 2 stop bits, commands end in CR LF), so
nothing can be read back: the driver sends the full setting it relies on, the sensitivity and the
output sense, and records what it sent. Filters and offsets stay as set on the front panel.

Registered in drivers/registry.py as `current_readout.amplifier.driver: sr570`, with its fields `port`,
`sensitivity` (as the front panel writes it) and `invert`.
"""

from __future__ import annotations

import logging
import re
import time
from dataclasses import dataclass
from typing import Any, Callable

from drivers.registry import AmplifierDriver, ConfigField
from drivers.transport import Transport

log = logging.getLogger(__name__)

SET_SENSITIVITY = "SENS {index:d}"  # 0 = 1 pA/V ... 27 = 1 mA/V
SET_INVERT = "INVT {on:d}"          # 0 non-inverted, 1 inverted output
SERIAL_SETTINGS = dict(baudrate=9600, bytesize=8, parity="N", stopbits=2, termination="\r\n")
COMMAND_PAUSE_S = 0.1
"""Between commands: the listen-only port has no handshake and the SR570 wakes its processor per command."""

_PREFIXES = {"p": 1e-12, "n": 1e-9, "u": 1e-6, "µ": 1e-6, "m": 1e-3}
SENSITIVITIES = tuple(
    (f"{mantissa} {prefix}A/V", mantissa * _PREFIXES[prefix])
    for prefix in ("p", "n", "u")
    for mantissa in (1, 2, 5, 10, 20, 50, 100, 200, 500)
) + (("1 mA/V", 1e-3),)
"""The SENS table of the manual: index -> (label, A/V)."""

_SENSITIVITY = re.compile(r"^\s*(\d+)\s*([pnuµm])A\s*/\s*V\s*$")


def parse_sensitivity(text: str) -> int:
    """The SENS index of a sensitivity such as "1 nA/V" or "200pA/V"; ValueError if it is not in the table."""
    match = _SENSITIVITY.match(str(text))
    if match:
        amps_per_volt = int(match.group(1)) * _PREFIXES[match.group(2)]
        for index, (_, value) in enumerate(SENSITIVITIES):
            if abs(value - amps_per_volt) <= 1e-6 * value:
                return index
    raise ValueError(f"{text!r} is not an SR570 sensitivity (1 pA/V ... 500 uA/V in 1-2-5 steps, or 1 mA/V)")


def sensitivity_label(text: str) -> str:
    """The table's own label of a sensitivity ("200pA/V" -> "200 pA/V"); ValueError if it is not in the table."""
    return SENSITIVITIES[parse_sensitivity(text)][0]


@dataclass(frozen=True)
class SR570Config:
    """An SR570 whose sensitivity the tool sets over RS-232 (and records): `current_readout.amplifier`."""

    port: str
    """A serial device (/dev/ttyUSB0, COM3) or a pyserial URL (socket://host:port, loop://)."""
    sensitivity: str
    """As the front panel writes it, e.g. "1 nA/V"."""
    invert: bool = False

    @property
    def gain_volts_per_amp(self) -> float:
        """The gain its sensitivity gives, V/A."""
        return 1.0 / SENSITIVITIES[parse_sensitivity(self.sensitivity)][1]


@dataclass(frozen=True)
class AmplifierSetting:
    """What was set on the amplifier, for the run's record."""

    sensitivity: str
    gain_volts_per_amp: float
    invert: bool
    commands: tuple[str, ...]

    def describe(self) -> str:
        sense = ", inverted" if self.invert else ""
        return f"SR570 at {self.sensitivity} ({self.gain_volts_per_amp:.3g} V/A{sense})"


class SR570:
    """The amplifier on a listen-only transport."""

    def __init__(self, transport: Transport, pause: Callable[[float], None] = time.sleep, pause_s: float = COMMAND_PAUSE_S):
        self.transport = transport
        self.name = transport.name
        self._pause = pause
        self.pause_s = pause_s
        self.setting: AmplifierSetting | None = None

    def configure(self, sensitivity: str, invert: bool = False) -> AmplifierSetting:
        """Set the sensitivity and the output sense; returns (and keeps) the record of what was sent."""
        index = parse_sensitivity(sensitivity)
        label, amps_per_volt = SENSITIVITIES[index]
        commands = (SET_SENSITIVITY.format(index=index), SET_INVERT.format(on=int(bool(invert))))
        for i, command in enumerate(commands):
            if i:
                self._pause(self.pause_s)
            self.transport.write(command)
        self.setting = AmplifierSetting(label, 1.0 / amps_per_volt, bool(invert), commands)
        log.info("%s: set %s", self.name, self.setting.describe())
        return self.setting

    @property
    def gain_volts_per_amp(self) -> float:
        if self.setting is None:
            raise RuntimeError("the SR570 has not been configured")
        return self.setting.gain_volts_per_amp

    def close(self) -> None:
        self.transport.close()


def open_amplifier(link: Transport, config: SR570Config, pause: Callable[[float], None]) -> AmplifierSetting:
    """The SR570 on `link`, set to the config's sensitivity and output sense: what was sent."""
    return SR570(link, pause=pause).configure(config.sensitivity, config.invert)


def record_setting(setting: AmplifierSetting) -> dict[str, Any]:
    """What the run's settings record of the SR570: the sensitivity, the output sense, the commands sent."""
    return {"sensitivity": setting.sensitivity, "invert": setting.invert, "commands": list(setting.commands)}


DRIVERS = (
    AmplifierDriver(
        "sr570", SR570Config,
        fields={"port": ConfigField(str), "sensitivity": ConfigField(str, normalise=sensitivity_label),
                "invert": ConfigField(bool, required=False, default=False)},
        link=SERIAL_SETTINGS, open=open_amplifier, record=record_setting,
        fixed_gain_refusal="an SR570's gain is its sensitivity",
    ),
)
"""Registered in drivers/registry.py: `driver: sr570` under `current_readout.amplifier` in the station file."""
