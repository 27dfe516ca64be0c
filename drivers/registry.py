"""The instrument drivers a station file may name: each driver module declares its entries, here they are found.

An entry says what a driver is (its `driver:` name in the station file, its role, the unit of its
setpoints), what it takes from the station file and how that is checked beyond the common checks, and
how to open it on a transport. `drivers/station.py` reads a station file by these entries and
`drivers/factory.py` opens instruments by them, so adding a driver is a new module that declares
`DRIVERS = (...)` plus its name in `DRIVER_MODULES`, touching neither.

The checks are data where they can be (a B2900's channel numbers and largest range, a DMM's offered
NPLCs and ranges), so that the station reader words every refusal alike; a driver's own check
(`check_axis`) says only what no datum can. The driver modules are imported on first use, not with this
module, and none of them imports pyvisa or pyserial before a connection is opened.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence, Union

from drivers.units import Unit

if TYPE_CHECKING:
    from drivers.current_readout import Voltmeter
    from drivers.protocols import SetpointSource
    from drivers.safety import ChannelLimits
    from drivers.station import AxisConfig, InstrumentConfig, ReadoutConfig
    from drivers.transport import Transport

DRIVER_MODULES = ("drivers.keysight_b2900", "drivers.keysight_dmm", "drivers.scpi_generic")
"""The modules whose `DRIVERS` are registered, in the order the station file's errors list them
(presets before generic drivers; sources before DMMs whatever the order here)."""


class Role(Enum):
    """What an instrument does in the station."""

    SOURCE = "setpoint source"
    """Carries axis offsets: a SetpointSource behind the safety envelope."""
    DMM = "DMM"
    """Reads the current amplifier's output voltage for the current readout."""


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


Driver = Union[SourceDriver, DmmDriver]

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
    """Every driver name, sources first, then DMMs: as the station file's errors list them."""
    return [d.name for role in Role for d in drivers(role)]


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


def source_units() -> list[Unit]:
    """The units of the registered sources, each once, in registration order."""
    return list(dict.fromkeys(d.unit for d in drivers(Role.SOURCE)))
