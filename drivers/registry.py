"""The instrument drivers a station file may name: each driver module declares its entries, here they are found.

An entry says what a driver is (its `driver:` name in the station file, its role, the unit of its
setpoints), what it takes from the station file and how that is checked beyond the common checks, and
how to open it on a transport. `drivers/station.py` reads a station file by these entries and
`drivers/factory.py` opens instruments by them, so adding a driver is a new module that declares
`DRIVERS = (...)` plus its name in `DRIVER_MODULES`, touching neither.

Sources and DMMs are VISA instruments, named under the station's `instruments`; an amplifier driver
is named by `current_readout.amplifier.driver`, takes its own fields beside it (`ConfigField`s) and is
set over a serial link (the factory decides which: a port, a dry run's). A fixed gain is no driver.
A controller (an SPM controller that positions the tip and reads the current itself, such as a Nanonis) is
the whole station: it is named by the station's `controller.driver`, takes its own fields beside it, and
opens as one SetpointSource that also carries the current readout.

The checks are data where they can be (a B2900's channel numbers and largest range, a DMM's offered
NPLCs and ranges, an amplifier's fields and their kinds), so that the station reader words every refusal
alike; a driver's own check (`check_axis`, a field's `normalise`) says only what no datum can. The driver
modules are imported on first use, not with this module, and none of them imports pyvisa or pyserial
before a connection is opened.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol, Sequence, Union

from drivers.units import Unit

if TYPE_CHECKING:
    from drivers.audit import AuditLog
    from drivers.current_readout import Voltmeter
    from drivers.protocols import JunctionReadout, SetpointSource
    from drivers.safety import ChannelLimits
    from drivers.station import AxisConfig, InstrumentConfig, ReadoutConfig
    from drivers.transport import Transport

DRIVER_MODULES = ("drivers.keysight_b2900", "drivers.keysight_dmm", "drivers.scpi_generic", "drivers.sr570",
                  "drivers.nanonis")
"""The modules whose `DRIVERS` are registered, in the order the station file's errors list them
(presets before generic drivers; sources before DMMs whatever the order here; amplifiers apart)."""


class Role(Enum):
    """What an instrument does in the station."""

    SOURCE = "setpoint source"
    """Carries axis offsets: a SetpointSource behind the safety envelope."""
    DMM = "DMM"
    """Reads the current amplifier's output voltage for the current readout."""
    AMPLIFIER = "current amplifier"
    """Converts the tunnelling current to the voltage the DMM reads, at a gain the tool sets and records."""
    CONTROLLER = "SPM controller"
    """Positions the tip and reads the current itself: the whole station, in place of instruments."""


INSTRUMENT_ROLES = (Role.SOURCE, Role.DMM)
"""The roles of the instruments under the station's `instruments` (VISA instruments), in the order their
names are listed; an amplifier is named under `current_readout.amplifier` instead."""


@dataclass(frozen=True)
class Templates:
    """The command templates a generic driver takes under its instrument's `commands`."""

    fields: Mapping[str, frozenset[str]]
    """Each template the driver takes -> the {fields} it may hold."""
    required: tuple[str, ...]
    build: Callable[..., Any]
    """The templates read (keyword per template) -> the driver's commands (InstrumentConfig.commands)."""
    lists: tuple[str, ...] = ("setup",)
    """The templates given as a list of commands rather than one."""


@dataclass(frozen=True)
class SourceDriver:
    """A driver whose channels carry axis offsets, in `unit`."""

    name: str
    unit: Unit
    open: Callable[["Transport", "InstrumentConfig", Sequence["AxisConfig"], str], "SetpointSource"]
    """(transport, its instrument's config, the axes it carries, its *IDN? reply) -> the source, configured."""
    label: str = ""
    """How refusals name the instrument: "a B2900 channel is 1 or 2"."""
    channel_numbers: tuple[int, ...] | None = None
    """The channel numbers it has; None: any channel name the commands can carry."""
    largest_level: float | None = None
    """The largest |setpoint| it can put out, in `unit`; None: no bound of its own."""
    templates: Templates | None = None
    """The command templates it needs (a generic driver); None: it has its own commands."""
    check_axis: Callable[["InstrumentConfig", str, "ChannelLimits"], tuple[str, str] | None] | None = None
    """(config, channel, limits) -> (the instrument's field at fault, why) where the driver cannot carry that
    channel's range, else None; reported once per instrument."""
    role: Role = field(default=Role.SOURCE, init=False)


@dataclass(frozen=True)
class DmmDriver:
    """A driver of a DC voltmeter reading the current amplifier."""

    name: str
    open: Callable[["Transport", "InstrumentConfig", "ReadoutConfig", str], "Voltmeter"]
    """(transport, its instrument's config, the current readout, its *IDN? reply) -> the voltmeter, configured."""
    read_query: Callable[["InstrumentConfig"], str]
    """The query of one reading: a dry run answers it with a plausible level."""
    nplc_choices: tuple[float, ...] | None = None
    """The integration times it offers, in power-line cycles; None: any up to the station's bound."""
    ranges_volts: tuple[float, ...] | None = None
    """The DC ranges it offers (besides AUTO); None: any positive range."""
    templates: Templates | None = None
    role: Role = field(default=Role.DMM, init=False)


@dataclass(frozen=True)
class ConfigField:
    """One field an amplifier driver takes under `current_readout.amplifier`, beside its `driver:`."""

    kind: type = str
    """str (a non-empty string), float (a finite number) or bool (true or false)."""
    required: bool = True
    """Refused as missing when absent; else `default` stands in for it."""
    default: Any = None
    normalise: Callable[[Any], Any] | None = None
    """The value as written -> the value kept ("200pA/V" -> "200 pA/V"); it raises ValueError, whose text is the
    refusal, for a value the driver cannot take. None: kept as written."""


class AmplifierConfig(Protocol):
    """What an amplifier driver's config (a frozen dataclass, its `AmplifierDriver.config`) holds."""

    port: str
    """Where its serial link is: a device (/dev/ttyUSB0, COM3) or a pyserial URL (socket://host:port, loop://)."""

    @property
    def gain_volts_per_amp(self) -> float:
        """The gain it will be set to, V/A."""


class AmplifierSetting(Protocol):
    """What an amplifier driver set, once it is configured."""

    @property
    def gain_volts_per_amp(self) -> float:
        """The gain set, V/A: the current readout divides by it."""

    def describe(self) -> str:
        """One line for the microscope's description: "SR570 at 1 nA/V (1e+09 V/A)"."""


@dataclass(frozen=True)
class AmplifierDriver:
    """A driver of a current amplifier whose gain the tool sets over a serial link, and records."""

    name: str
    config: type
    """Its config's class, built from the fields read (a keyword per field); a station's amplifier is opened
    by the entry whose config it is."""
    fields: Mapping[str, ConfigField]
    """The fields it takes beside `driver:` (among them `port`, its link), in the order they are read."""
    link: Mapping[str, Any]
    """Its serial link's settings: baud rate, byte size, parity, stop bits, termination (SerialTransport's keywords)."""
    open: Callable[["Transport", "AmplifierConfig", Callable[[float], None]], "AmplifierSetting"]
    """(its link, its config, the pause between commands) -> what was set, once configured."""
    record: Callable[["AmplifierSetting"], Mapping[str, Any]]
    """What was set -> what the run's settings record of it (besides its driver's name and its gain)."""
    fixed_gain_refusal: str = "its gain is what the tool sets"
    """Why a fixed gain beside its `driver:` is refused: "an SR570's gain is its sensitivity"."""
    role: Role = field(default=Role.AMPLIFIER, init=False)

    def required(self) -> list[str]:
        """The fields a station file must give it."""
        return [key for key, spec in self.fields.items() if spec.required]


class Controller(Protocol):
    """What a controller driver opens: a SetpointSource of the tip's offsets (its `channels`) with the readout."""

    channels: tuple[str, ...]
    unit: str
    readout: "JunctionReadout"

    def write_setpoint(self, channel: str, level: float, confirm: bool = True) -> None: ...

    def read_setpoint(self, channel: str) -> float: ...

    def describe(self) -> str:
        """One line for the microscope's description: where it is and what it found at connect."""

    def record(self) -> Mapping[str, Any]:
        """What the run's settings record of it."""

    def where_left(self) -> str:
        """Once the offsets are back at zero: where the tip is left, and anything else the operator must know."""

    def close(self) -> None: ...


@dataclass(frozen=True)
class ControllerDriver:
    """A driver of an SPM controller that is the whole station: positioner and current readout in one."""

    name: str
    unit: Unit
    channels: tuple[str, ...]
    """Its channels for the axes x, y and z, in that order (the envelope's channel names)."""
    config: type
    """Its config's class, built from the fields read (a keyword per field)."""
    fields: Mapping[str, ConfigField]
    """The fields it takes beside `driver:` under the station's `controller`, in the order they are read."""
    open: Callable[[Any, "AuditLog", bool, Mapping[str, "ChannelLimits"]], Controller]
    """(its config, the audit log, dry run?, the envelope's limits by channel) -> the controller, checked and set."""
    label: str = ""
    """How messages name it: "Nanonis controller"."""
    role: Role = field(default=Role.CONTROLLER, init=False)

    def required(self) -> list[str]:
        """The fields a station file must give it."""
        return [key for key, spec in self.fields.items() if spec.required]


Driver = Union[SourceDriver, DmmDriver, AmplifierDriver, ControllerDriver]

_registered: dict[str, Driver] = {}
_loaded = False


def _load() -> None:
    global _loaded
    if not _loaded:
        _loaded = True
        for module in DRIVER_MODULES:
            for driver in importlib.import_module(module).DRIVERS:
                register(driver)


def register(driver: Driver) -> Driver:
    """Add a driver (the modules of DRIVER_MODULES are added on first use); ValueError if its name is taken."""
    if driver.name in _registered:
        raise ValueError(f"a driver named {driver.name!r} is already registered")
    _registered[driver.name] = driver
    return driver


def unregister(name: str) -> None:
    """Remove a driver added with `register` (for tests)."""
    _load()
    del _registered[name]


def drivers(role: Role | None = None) -> list[Driver]:
    """The registered drivers (of one role), in registration order."""
    _load()
    return [d for d in _registered.values() if role is None or d.role is role]


def names() -> list[str]:
    """Every instrument driver's name (what `instruments.*.driver` may be), sources first, then DMMs: as the
    station file's errors list them."""
    return [d.name for role in INSTRUMENT_ROLES for d in drivers(role)]


def find(name: Any, role: Role | None = None) -> Driver | None:
    """The driver called `name` (of `role`, if given), or None."""
    _load()
    driver = _registered.get(name) if isinstance(name, str) else None
    return driver if driver is not None and (role is None or driver.role is role) else None


def source(name: Any) -> SourceDriver | None:
    """The source driver called `name`, or None."""
    return find(name, Role.SOURCE)


def dmm(name: Any) -> DmmDriver | None:
    """The DMM driver called `name`, or None."""
    return find(name, Role.DMM)


def instrument(name: Any) -> SourceDriver | DmmDriver | None:
    """The instrument driver (a source's or a DMM's) called `name`, or None."""
    driver = find(name)
    return driver if driver is not None and driver.role in INSTRUMENT_ROLES else None


def amplifier(name: Any) -> AmplifierDriver | None:
    """The amplifier driver called `name`, or None."""
    return find(name, Role.AMPLIFIER)


def controller(name: Any) -> ControllerDriver | None:
    """The controller driver called `name`, or None."""
    return find(name, Role.CONTROLLER)


def amplifier_of(config: Any) -> AmplifierDriver | None:
    """The amplifier driver whose config `config` is, or None (a fixed gain is no driver's)."""
    return next((d for d in drivers(Role.AMPLIFIER) if isinstance(config, d.config)), None)


def source_units() -> list[Unit]:
    """The units of the registered sources, each once, in registration order."""
    return list(dict.fromkeys(d.unit for d in drivers(Role.SOURCE)))
