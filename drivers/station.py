"""The station file: which instruments carry the piezo offsets and read the current, and their limits.

`load_station(path)` reads the YAML into frozen dataclasses and reports every wrong or missing field
(`FILE: FIELD: reason`, one line each) in one StationError, before any instrument is touched. The
annotated example is `profiles/station.example.yaml`.

The instruments are read by the drivers registered in drivers/registry.py: which `driver:` names exist,
which instruments may carry an axis or read the current, and each driver's own checks (its channels,
its largest range, its command templates). So is the current amplifier: a fixed gain (no driver), or
the fields of the amplifier driver its `driver:` names, each checked as that driver's entry says.

An axis's limits are in the unit of the instrument carrying it and their fields are named after that
unit (drivers/units.py): `min_volts`, `max_volts`, `max_step_volts`, `max_slew_volts_per_s` and
`angstrom_per_volt` for a voltage source, `min_metres`, ..., `max_slew_metres_per_s` (and no calibration:
a metre is 1e10 Å) for one that takes metres. The three axes share one envelope, so their instruments
must take one unit.

Every value is checked against what it may hold, so that a damaged file is refused here and never
reaches an instrument: numbers must be finite, and the fields that set how long things take are
bounded so that every move, and above all a return to zero, ends in bounded time:
- `settle_s` 0 to SETTLE_MAX_S, `timeout_ms` 1 to TIMEOUT_MAX_MS, a generic DMM's `nplc` at most NPLC_MAX;
- the max slew and max step (`max_slew_volts_per_s`, `max_step_volts` in volts) such that a move across
  the channel's whole range (min to max, longer than any return to zero) takes at most RAMP_MAX_S of
  pacing and RAMP_WRITES_MAX writes;
- a generic source's `set_volts` template must send text that reads back as the level checked, within
  the channel's resolution (1/1000 of its max step), over the channel's whole range.

A station may instead be one SPM controller that positions the tip and reads the current itself (a
Nanonis): a `controller` section names its driver (drivers/registry.py, role CONTROLLER) and that driver's
fields, the axes give only their limits (in the controller's unit, metres for a Nanonis), and there are no
`instruments`, `current_readout` or `visa_backend`. It is read into a ControllerStation.
"""

from __future__ import annotations

import dataclasses
import math
import re
import string
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import yaml

from drivers import registry, yamlfile
from drivers.errors import StationError
from drivers.files import FileTooLargeError, NotRegularFileError, read_regular_file
from drivers.registry import (
    AmplifierConfig,
    AmplifierDriver,
    ConfigField,
    ControllerDriver,
    DmmDriver,
    Role,
    SourceDriver,
    Templates,
)
from drivers.safety import ChannelLimits
from drivers.units import Unit

__all__ = ["StationError", "StationConfig", "ControllerStation", "load_station", "parse_station"]

DEFAULT_VISA_BACKEND = "@py"
DEFAULT_TIMEOUT_MS = 2000
AXES = ("x", "y", "z")
FILE_MAX_BYTES = 1 << 20
"""A station file is a page of text; anything larger is not one."""
SETTLE_MAX_S = 10.0
"""The longest wait after a move: piezos settle in milliseconds, and a lift makes thousands of moves."""
TIMEOUT_MAX_MS = 60_000
"""The longest wait for a reply: a lost instrument costs a few of them on the way back to zero."""
NPLC_MAX = 100.0
"""The longest integration of a generic DMM, in power-line cycles (2 s at 50 Hz)."""
RAMP_MAX_S = 120.0
"""The longest a move across a channel's whole range may take at its slew: bounds every return to zero."""
RAMP_WRITES_MAX = 50_000
"""The most writes a move across a channel's whole range may take (about a minute at 1 ms a write)."""
CHANNEL_NAME_MAX = 32
_CHANNEL_NAME = re.compile(r"[!-~]{1,%d}" % CHANNEL_NAME_MAX)  # it goes into commands: no space, no line break
TEMPLATE_NUMBER_MAX = 100
"""The largest width or precision in a template's format spec (`{volts:.1000000000f}` would fill memory)."""


@dataclass(frozen=True)
class InstrumentConfig:
    """One VISA instrument."""

    name: str
    driver: str
    address: str
    """A VISA resource string, e.g. TCPIP::192.168.1.21::5025::SOCKET."""
    expected_idn: str
    """A substring the instrument's *IDN? reply must contain."""
    timeout_ms: int = DEFAULT_TIMEOUT_MS
    read_termination: str = "\n"
    write_termination: str = "\n"
    commands: Any = None
    """The command templates of a generic driver (its `Templates.build`); None for a preset."""


@dataclass(frozen=True)
class AxisConfig:
    """One piezo axis: the channel that carries its offset, its calibration and the channel's limits.

    `angstrom_per_unit` is Å per unit of the channel's setpoints (`limits.unit`): the station's
    `angstrom_per_volt` for a voltage source, fixed by the unit for one that takes a length.
    """

    axis: str
    instrument: str
    channel: str
    angstrom_per_unit: float
    limits: ChannelLimits

    @property
    def channel_id(self) -> str:
        """The envelope's name for the channel: `instrument:channel`."""
        return f"{self.instrument}:{self.channel}"


@dataclass(frozen=True)
class FixedGain:
    """An amplifier whose gain is set by hand and written in the station file."""

    gain_volts_per_amp: float


@dataclass(frozen=True)
class ReadoutConfig:
    """The current readout: a DMM reading the amplifier's output."""

    dmm: str
    nplc: float
    range_volts: float | None
    """The DMM's DC range in V; None for auto range."""
    amplifier: FixedGain | AmplifierConfig
    """A fixed gain, or the config of the amplifier driver that sets the gain (e.g. drivers.sr570.SR570Config)."""


@dataclass(frozen=True)
class StationConfig:
    """A station of real instruments."""

    path: str
    instruments: Mapping[str, InstrumentConfig]
    axes: Mapping[str, AxisConfig]
    readout: ReadoutConfig
    visa_backend: str = DEFAULT_VISA_BACKEND

    def source_instruments(self) -> list[str]:
        """The instruments that carry offsets, in axis order."""
        return list(dict.fromkeys(self.axes[a].instrument for a in AXES))

    def with_addresses(self, addresses: Mapping[str, str], amplifier_port: str | None = None) -> "StationConfig":
        """The same station with some instruments at other addresses (e.g. a virtual lab's ports)."""
        unknown = set(addresses) - set(self.instruments)
        if unknown:
            raise KeyError(f"no such instrument(s) {', '.join(sorted(unknown))}")
        instruments = {
            name: dataclasses.replace(inst, address=addresses.get(name, inst.address))
            for name, inst in self.instruments.items()
        }
        readout = self.readout
        if amplifier_port is not None:
            if isinstance(readout.amplifier, FixedGain):  # every amplifier driver's is on a serial port
                raise ValueError("the station's amplifier has no serial port")
            readout = dataclasses.replace(readout, amplifier=dataclasses.replace(readout.amplifier, port=amplifier_port))
        return dataclasses.replace(self, instruments=MappingProxyType(instruments), readout=readout)


@dataclass(frozen=True)
class ControllerConfig:
    """The station's SPM controller: its driver's name and that driver's config (e.g. drivers.nanonis.NanonisConfig)."""

    driver: str
    config: Any


@dataclass(frozen=True)
class ControllerStation:
    """A station that is one SPM controller, which positions the tip and reads the current itself.

    Each axis's `instrument` is the controller's driver name and its `channel` the controller's own channel
    for it (X, Y, Z on a Nanonis), which is also the envelope's name for the channel.
    """

    path: str
    controller: ControllerConfig
    axes: Mapping[str, AxisConfig]

    def with_controller(self, **fields: Any) -> "ControllerStation":
        """The same station with some of the controller's fields changed (e.g. a virtual controller's port)."""
        config = dataclasses.replace(self.controller.config, **fields)
        return dataclasses.replace(self, controller=dataclasses.replace(self.controller, config=config))


def load_station(path: str | Path) -> StationConfig | ControllerStation:
    """Read and check a station file; StationError lists every problem as `FILE: FIELD: reason`."""
    path = Path(path)
    try:
        text = read_regular_file(path, follow_links=True, max_bytes=FILE_MAX_BYTES).decode("utf-8")
    except FileNotFoundError:
        raise StationError([f"{path}: no such station file"]) from None
    except NotRegularFileError:  # a FIFO or a device would hang the read, or never end it
        raise StationError([f"{path}: not a regular file; give the path of a station YAML file"]) from None
    except FileTooLargeError as exc:
        raise StationError([f"{path}: {exc.size} bytes, too large for a station file "
                            f"(at most {FILE_MAX_BYTES} bytes)"]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StationError([f"{path}: cannot be read ({exc.__class__.__name__})"]) from None
    try:
        data = yamlfile.load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "YAML"
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())  # one line, whatever PyYAML says
        raise StationError([f"{path}: {where}: not valid YAML ({problem})"]) from None
    except RecursionError:  # nested deeper than PyYAML's composer can follow
        raise StationError([f"{path}: not valid YAML (nested too deep)"]) from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise StationError([f"{path}: not valid YAML ({' '.join(str(exc).split())})"]) from None
    return parse_station(data, str(path))


def parse_station(data: Any, source: str = "<station>") -> StationConfig | ControllerStation:
    """A station from already-parsed YAML; `source` names it in the errors."""
    return _Reader(source).station(data)


_REFUSED = object()
"""A driver's field whose value was refused (its problem reported): unlike None, which a field may default to."""


class _Reader:
    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def problem(self, field: str, reason: str) -> None:
        self.problems.append(f"{self.source}: {field}: {reason}")

    # --- small readers: each reports its own problem and returns None when the value is unusable

    def mapping(self, data: Any, field: str, allowed: tuple[str, ...] | None = None) -> dict | None:
        if not isinstance(data, dict):
            self.problem(field, f"must be a mapping, found {_kind(data)}")
            return None
        if allowed is not None:
            self.known(data, field, allowed)
        return data

    def known(self, data: dict, field: str, allowed: tuple[str, ...]) -> None:
        for key in data:
            if key not in allowed:
                self.problem(_join(field, str(key)), f"unknown field (expected one of {', '.join(allowed)})")

    def text(self, data: dict, key: str, field: str, required: bool = True, default: str | None = None) -> str | None:
        if key not in data or data[key] is None:
            if required:
                self.problem(_join(field, key), "missing")
            return default
        value = data[key]
        if not isinstance(value, str) or not value.strip():
            self.problem(_join(field, key), f"must be a non-empty string, found {_kind(value)}")
            return None
        return value

    def number(self, data: dict, key: str, field: str, required: bool = True, default: float | None = None) -> float | None:
        if key not in data or data[key] is None:
            if required:
                self.problem(_join(field, key), "missing")
            return default
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.problem(_join(field, key), f"must be a number, found {_kind(value)}")
            return None
        try:
            number = float(value)
        except OverflowError:  # an integer beyond any float
            number = math.inf
        if not math.isfinite(number):
            self.problem(_join(field, key), f"must be a finite number, found {_kind(value)}")
            return None
        return number

    # --- the sections

    def station(self, data: Any) -> StationConfig | ControllerStation:
        top = self.mapping(data, "", ("visa_backend", "instruments", "axes", "current_readout", "controller"))
        if top is None:
            self.problems = [f"{self.source}: the station file must be a mapping, found {_kind(data)}"]
            raise StationError(self.problems)
        if "controller" in top:
            return self.controller_station(top)
        backend = self.text(top, "visa_backend", "", required=False, default=DEFAULT_VISA_BACKEND)
        instruments = self.instruments(top.get("instruments"))
        axes = self.axes(top.get("axes"), instruments)
        readout = self.readout(top.get("current_readout"), instruments)
        if self.problems:
            raise StationError(self.problems)
        return StationConfig(
            path=self.source,
            instruments=MappingProxyType(instruments),
            axes=MappingProxyType(axes),
            readout=readout,
            visa_backend=backend,
        )

    def instruments(self, data: Any) -> dict[str, InstrumentConfig]:
        if data is None:
            self.problem("instruments", "missing")
            return {}
        section = self.mapping(data, "instruments")
        if section is None:
            return {}
        result = {}
        for name, entry in section.items():
            field = f"instruments.{name}"
            keys = ("driver", "address", "expected_idn", "timeout_ms", "read_termination", "write_termination", "commands")
            entry = self.mapping(entry, field, keys)
            if entry is None:
                continue
            driver = self.text(entry, "driver", field)
            if driver is not None and registry.controller(driver) is not None:
                self.problem(f"{field}.driver", f"{driver} is an SPM controller, which is the whole station: name it "
                                                f"under controller (driver: {driver}), in place of instruments and "
                                                "current_readout")
                driver = None
            elif driver is not None and registry.instrument(driver) is None:
                self.problem(f"{field}.driver", f"unknown driver {driver!r} (expected one of {', '.join(registry.names())})")
                driver = None
            address = self.text(entry, "address", field)
            if address is not None:
                reason = _address_problem(address)
                if reason:
                    self.problem(f"{field}.address", reason)
            expected_idn = self.text(entry, "expected_idn", field)
            timeout = self.number(entry, "timeout_ms", field, required=False, default=DEFAULT_TIMEOUT_MS)
            if timeout is not None and not (1 <= timeout <= TIMEOUT_MAX_MS and timeout == int(timeout)):
                self.problem(f"{field}.timeout_ms",
                             f"must be a whole number of ms between 1 and {TIMEOUT_MAX_MS}, found {timeout:g}")
            terminations = {}
            for key in ("read_termination", "write_termination"):
                value = entry.get(key, "\n")
                if not isinstance(value, str):
                    self.problem(f"{field}.{key}", f"must be a string such as \"\\n\", found {_kind(value)}")
                terminations[key] = value
            commands = None
            templates = None if driver is None else registry.instrument(driver).templates
            if templates is not None:
                commands = self.commands(entry.get("commands"), f"{field}.commands", driver, templates)
            elif driver is not None and "commands" in entry:
                self.problem(f"{field}.commands", f"only generic drivers take command templates; {driver} has its own")
            if None not in (driver, address, expected_idn, timeout):
                result[name] = InstrumentConfig(
                    name=str(name), driver=driver, address=address, expected_idn=expected_idn,
                    timeout_ms=int(timeout), commands=commands, **terminations,
                )
            else:
                result[name] = None  # known, but unusable: references to it are not reported again
        return result

    def controller_station(self, top: dict) -> ControllerStation:
        for key in ("visa_backend", "instruments", "current_readout"):
            if key in top:
                self.problem(key, "a station with a controller has none: the controller positions the tip and "
                                  "reads the current; remove it")
        driver, config = self.controller(top["controller"])
        axes = self.controller_axes(top.get("axes"), driver, config)
        if self.problems:
            raise StationError(self.problems)
        return ControllerStation(path=self.source, controller=ControllerConfig(driver.name, config),
                                 axes=MappingProxyType(axes))

    def controller(self, data: Any) -> tuple[ControllerDriver | None, Any]:
        field = "controller"
        choices = _one_of([d.name for d in registry.drivers(Role.CONTROLLER)])
        entry = self.mapping(data, field)
        if entry is None:
            return None, None
        name = self.text(entry, "driver", field)
        named = registry.controller(name)
        if named is None:
            if name is not None:
                self.problem(f"{field}.driver", f"unknown controller driver {name!r} (expected {choices})")
            return None, None
        self.known(entry, field, ("driver",) + tuple(named.fields))
        return named, self.driver_config(entry, field, named)

    def controller_axes(self, data: Any, driver: ControllerDriver | None, config: Any) -> dict[str, AxisConfig]:
        if data is None:
            self.problem("axes", "missing")
            return {}
        section = self.mapping(data, "axes", AXES)
        if section is None:
            return {}
        # Without a usable driver the fields are read in the first controller's unit, so that each is still judged.
        unit = driver.unit if driver is not None else registry.drivers(Role.CONTROLLER)[0].unit
        timeout_s = getattr(config, "timeout_ms", None)
        timeout_s = None if timeout_s is None else timeout_s / 1000.0
        result = {}
        for index, axis in enumerate(AXES):
            field = f"axes.{axis}"
            if axis not in section:
                self.problem(field, "missing (every axis x, y, z needs its limits)")
                continue
            entry = self.mapping(section[axis], field)
            if entry is None:
                continue
            names = unit.limit_fields()
            for key in entry:
                if key in ("instrument", "channel"):
                    self.problem(f"{field}.{key}", "a controller's axis is its own (no instrument or channel); remove it")
            self.known(entry, field, ("instrument", "channel") + tuple(names.values()))
            limits = self.limits(entry, field, unit, None)
            # A move of one step is answered once made (at the slew limit, the speed set on the controller):
            # it must come within the reply timeout.
            if limits is not None and timeout_s is not None and limits.max_step / limits.max_slew_per_s > timeout_s / 2:
                self.problem(f"{field}.{names['max_slew_per_s']}",
                             f"too slow for the controller's timeout: one step ({limits.max_step:g} {unit.symbol}) takes "
                             f"{limits.max_step / limits.max_slew_per_s:.3g} s at it, more than half of timeout_ms "
                             f"({timeout_s * 1000:g} ms); give a faster slew, a smaller step or a longer timeout")
                limits = None
            if limits is not None and driver is not None:
                result[axis] = AxisConfig(axis, driver.name, driver.channels[index], unit.angstrom_per_unit, limits)
        return result

    def commands(self, data: Any, field: str, driver: str, spec: Templates) -> Any:
        if data is None:
            self.problem(field, f"missing: a {driver} needs its command templates")
            return None
        allowed = tuple(spec.fields)
        data = self.mapping(data, field, allowed)
        if data is None:
            return None
        values: dict[str, Any] = {}
        ok = True
        for key in allowed:
            if key not in data:
                if key in spec.required:
                    self.problem(f"{field}.{key}", "missing")
                    ok = False
                continue
            templates = data[key]
            listed = key in spec.lists
            if listed:
                if not isinstance(templates, list):
                    self.problem(f"{field}.{key}", f"must be a list of commands, found {_kind(templates)}")
                    ok = False
                    continue
            else:
                templates = [templates]
            for i, template in enumerate(templates):
                where = f"{field}.{key}" + (f"[{i}]" if listed else "")
                reason = _template_problem(template, spec.fields[key])
                if reason:
                    self.problem(where, reason)
                    ok = False
            values[key] = tuple(templates) if listed else templates[0]
        if not ok:
            return None
        return spec.build(**values)

    def axes(self, data: Any, instruments: dict) -> dict[str, AxisConfig]:
        if data is None:
            self.problem("axes", "missing")
            return {}
        section = self.mapping(data, "axes", AXES)
        if section is None:
            return {}
        result = {}
        used: dict[tuple[str, str], str] = {}
        refused_instruments: set[str] = set()  # one problem per instrument, not one per axis it carries
        envelope_unit: tuple[str, Unit] | None = None  # (the first axis on a usable source, its unit)
        for axis in AXES:
            field = f"axes.{axis}"
            if axis not in section:
                self.problem(field, "missing (every axis x, y, z needs a channel)")
                continue
            entry = self.mapping(section[axis], field)
            if entry is None:
                continue
            # The fields an axis takes are named after its instrument's unit: find it before judging them.
            driver = _source_driver(instruments, entry.get("instrument"))
            unit = driver.unit if driver is not None else _unit_named_in(entry)
            calibration = unit.calibration_field
            self.known(entry, field, ("instrument", "channel") + ((calibration,) if calibration else ())
                       + tuple(unit.limit_fields().values()))
            name = self.text(entry, "instrument", field)
            inst = None
            if name is not None:
                if name not in instruments:
                    self.problem(f"{field}.instrument", f"no instrument {name!r} under instruments")
                else:
                    inst = instruments[name]
                    if inst is not None and registry.source(inst.driver) is None:
                        self.problem(f"{field}.instrument", f"{name} is a {inst.driver}, not a voltage source")
                        inst = None
            if inst is None:
                driver = None
            elif envelope_unit is None:
                envelope_unit = (axis, unit)
            elif unit != envelope_unit[1]:
                first, first_unit = envelope_unit
                self.problem(f"{field}.instrument", f"{name} takes {unit.plural}, but axis {first}'s instrument takes "
                                                    f"{first_unit.plural}: the three axes share one envelope, in one unit")
                inst = driver = None
            channel = self.channel(entry, field, driver)
            if name is not None and channel is not None:
                if (name, channel) in used:
                    self.problem(f"{field}.channel", f"{name} channel {channel} already carries axis {used[name, channel]}")
                used[name, channel] = axis
            if calibration is None:
                angstrom_per_unit = unit.angstrom_per_unit
            else:
                angstrom_per_unit = self.number(entry, calibration, field)
                if angstrom_per_unit == 0.0:
                    self.problem(f"{field}.{calibration}", "must not be 0")
                    angstrom_per_unit = None
            limits = self.limits(entry, field, unit, driver)
            templates_usable = driver is not None and (driver.templates is None or inst.commands is not None)
            if templates_usable and driver.check_axis is not None and channel is not None and limits is not None \
                    and name not in refused_instruments:
                found = driver.check_axis(inst, channel, limits)
                if found:
                    where, reason = found
                    self.problem(f"instruments.{name}.{where}", f"{reason} (axis {axis})")
                    refused_instruments.add(name)
            if None not in (name, channel, angstrom_per_unit, limits):
                result[axis] = AxisConfig(axis, name, channel, angstrom_per_unit, limits)
        return result

    def channel(self, entry: dict, field: str, driver: SourceDriver | None) -> str | None:
        if "channel" not in entry or entry["channel"] is None:
            self.problem(f"{field}.channel", "missing")
            return None
        value = entry["channel"]
        if driver is not None and driver.channel_numbers is not None:
            if isinstance(value, bool) or value not in driver.channel_numbers:
                self.problem(f"{field}.channel",
                             f"a {driver.label} channel is {_one_of(driver.channel_numbers)}, found {value!r}")
                return None
        elif (isinstance(value, bool) or not isinstance(value, (int, str))
              or (isinstance(value, int) and value.bit_length() > 64) or not _CHANNEL_NAME.fullmatch(str(value))):
            self.problem(f"{field}.channel", f"must be a channel number or name (up to {CHANNEL_NAME_MAX} "
                                             f"printable characters, no spaces), found {_kind(value)}")
            return None
        return str(value)

    def limits(self, entry: dict, field: str, unit: Unit, driver: SourceDriver | None) -> ChannelLimits | None:
        names = unit.limit_fields()
        values = {attr: self.number(entry, key, field, required=(attr != "settle_s"),
                                    default=0.0 if attr == "settle_s" else None)
                  for attr, key in names.items()}
        lo, hi, step, slew, settle = (values[attr] for attr in names)
        u = unit.symbol
        ok = None not in values.values()
        if lo is not None and lo > 0:
            self.problem(f"{field}.{names['minimum']}",
                         f"must be <= 0 {u}: the limits must include 0 {u}, the origin (found {lo:g})")
            ok = False
        if hi is not None and hi < 0:
            self.problem(f"{field}.{names['maximum']}",
                         f"must be >= 0 {u}: the limits must include 0 {u}, the origin (found {hi:g})")
            ok = False
        if lo is not None and hi is not None and lo == hi:
            self.problem(f"{field}.{names['maximum']}", f"equals {names['minimum']}: the channel could never move")
            ok = False
        for attr, value in (("max_step", step), ("max_slew_per_s", slew)):
            if value is not None and not value > 0:
                self.problem(f"{field}.{names[attr]}", f"must be positive, found {value:g}")
                ok = False
        if settle is not None and not 0 <= settle <= SETTLE_MAX_S:
            self.problem(f"{field}.settle_s", f"must be between 0 and {SETTLE_MAX_S:g} s, found {settle:g}")
            ok = False
        if ok and driver is not None and driver.largest_level is not None:
            largest = driver.largest_level
            if max(abs(lo), abs(hi)) > largest:
                self.problem(f"{field}.{names['maximum'] if abs(hi) >= abs(lo) else names['minimum']}",
                             f"beyond the {driver.label}'s largest range, {largest:g} {u}")
                ok = False
        if ok:
            width = hi - lo
            if width / slew > RAMP_MAX_S:
                self.problem(f"{field}.{names['max_slew_per_s']}",
                             f"too slow: a move across the whole range ({width:g} {u}) would take {width / slew:.3g} s "
                             f"at {slew:g} {u}/s, more than the {RAMP_MAX_S:g} s allowed (which bounds every move and every "
                             f"return to zero); give at least {width / RAMP_MAX_S:.3g} {u}/s, or narrow the limits")
                ok = False
            if width / step > RAMP_WRITES_MAX:
                self.problem(f"{field}.{names['max_step']}",
                             f"too small: a move across the whole range ({width:g} {u}) would take {width / step:.3g} "
                             f"writes, more than the {RAMP_WRITES_MAX} allowed; give at least {width / RAMP_WRITES_MAX:.3g} {u}, "
                             "or narrow the limits")
                ok = False
        if not ok:
            return None
        return ChannelLimits(lo, hi, max_step=step, max_slew_per_s=slew, settle_s=settle, unit=u)

    def readout(self, data: Any, instruments: dict) -> ReadoutConfig | None:
        field = "current_readout"
        if data is None:
            self.problem(field, "missing")
            return None
        entry = self.mapping(data, field, ("dmm", "nplc", "range_volts", "amplifier"))
        if entry is None:
            return None
        name = self.text(entry, "dmm", field)
        driver: DmmDriver | None = None
        if name is not None:
            if name not in instruments:
                self.problem(f"{field}.dmm", f"no instrument {name!r} under instruments")
                name = None
            elif instruments[name] is not None:
                driver = registry.dmm(instruments[name].driver)
                if driver is None:
                    self.problem(f"{field}.dmm", f"{name} is a {instruments[name].driver}, not a DMM")
                    name = None
        # A DMM that offers only some integration times and ranges is held to them; any other to the bounds.
        choices = None if driver is None else driver.nplc_choices
        nplc = self.number(entry, "nplc", field)
        if nplc is not None and (nplc not in choices if choices else not 0 < nplc <= NPLC_MAX):
            self.problem(f"{field}.nplc", f"{nplc:g} is not offered (choose one of {_listed(choices)})" if choices
                         else f"must be positive and at most {NPLC_MAX:g} power-line cycles, found {nplc:g}")
            nplc = None
        ranges = None if driver is None else driver.ranges_volts
        range_volts: float | None = None
        range_ok = True
        raw = entry.get("range_volts")
        if raw is None:
            self.problem(f"{field}.range_volts", "missing (a range in V, or AUTO)")
            range_ok = False
        elif isinstance(raw, str) and raw.strip().upper() == "AUTO":
            range_volts = None
        else:
            range_volts = self.number(entry, "range_volts", field)
            if range_volts is None:
                range_ok = False
            elif ranges and range_volts not in ranges:
                self.problem(f"{field}.range_volts", f"no {range_volts:g} V range (choose one of {_listed(ranges)}, or AUTO)")
                range_ok = False
            elif not range_volts > 0:
                self.problem(f"{field}.range_volts", "must be positive, or AUTO")
                range_ok = False
        amplifier = self.amplifier(entry.get("amplifier"), f"{field}.amplifier")
        if None in (name, nplc, amplifier) or not range_ok:
            return None
        return ReadoutConfig(name, nplc, range_volts, amplifier)

    def amplifier(self, data: Any, field: str) -> FixedGain | AmplifierConfig | None:
        drivers: list[AmplifierDriver] = registry.drivers(Role.AMPLIFIER)
        if data is None:
            ways = "".join(f", or driver: {d.name}" + (f" with {_all_of(d.required())}" if d.required() else "")
                           for d in drivers)
            self.problem(field, f"missing (gain_volts_per_amp{ways})")
            return None
        entry = self.mapping(data, field)
        if entry is None:
            return None
        # A named driver is held to its own fields; without one (or with an unknown one), to any driver's.
        named = registry.amplifier(entry.get("driver")) if "driver" in entry else None
        fields = tuple(named.fields) if named is not None else tuple(dict.fromkeys(k for d in drivers for k in d.fields))
        self.known(entry, field, ("gain_volts_per_amp", "driver") + fields)
        if "driver" not in entry:
            extra = [k for k in fields if k in entry]
            if extra:
                takers = [d.name for d in drivers if extra[0] in d.fields]
                self.problem(f"{field}.{extra[0]}",
                             f"only an amplifier with a driver takes it; add driver: {_one_of(takers)}, or remove it")
            gain = self.number(entry, "gain_volts_per_amp", field)
            if gain == 0.0:
                self.problem(f"{field}.gain_volts_per_amp", "must not be 0")
                return None
            return None if gain is None else FixedGain(gain)
        name = self.text(entry, "driver", field)
        if named is None:
            if name is not None:
                self.problem(f"{field}.driver",
                             f"unknown amplifier driver {name!r} (expected {_one_of([d.name for d in drivers])})")
            return None
        if "gain_volts_per_amp" in entry:
            self.problem(f"{field}.gain_volts_per_amp", f"{named.fixed_gain_refusal}; remove the fixed gain")
        return self.driver_config(entry, field, named)

    def driver_config(self, entry: dict, field: str, named: Any) -> Any:
        """A driver's config from its fields in `entry` (each checked by `setting`), None if any was refused."""
        values = {}
        usable = True
        for key, spec in named.fields.items():
            found = self.setting(entry, key, field, spec)
            if found is _REFUSED:
                usable = False
            else:
                values[key] = found
        return named.config(**values) if usable else None

    def setting(self, entry: dict, key: str, field: str, spec: ConfigField) -> Any:
        """One field of a driver's (its ConfigField says of what kind), or _REFUSED once its problem is reported."""
        reported = len(self.problems)
        if spec.kind is bool:
            value = entry.get(key, spec.default)
            if key not in entry and spec.required:
                self.problem(_join(field, key), "missing")
            elif not isinstance(value, bool):
                self.problem(_join(field, key), f"must be true or false, found {_kind(value)}")
        elif spec.kind is float:
            value = self.number(entry, key, field, required=spec.required, default=spec.default)
        else:
            value = self.text(entry, key, field, required=spec.required, default=spec.default)
        if len(self.problems) > reported:
            return _REFUSED
        if spec.normalise is not None and value is not None:
            try:
                value = spec.normalise(value)
            except ValueError as exc:
                self.problem(_join(field, key), str(exc))
                return _REFUSED
        return value


def _join(field: str, key: str) -> str:
    return f"{field}.{key}" if field else key


def _listed(numbers: tuple[float, ...]) -> str:
    return ", ".join(f"{n:g}" for n in numbers)


def _one_of(items: Sequence[object]) -> str:
    """1 or 2; 1, 2 or 4."""
    return _series(items, "or")


def _all_of(items: Sequence[object]) -> str:
    """port and sensitivity; a, b and c."""
    return _series(items, "and")


def _series(items: Sequence[object], conjunction: str) -> str:
    words = [str(n) for n in items]
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} {conjunction} {words[-1]}"


def _source_driver(instruments: Mapping[str, InstrumentConfig | None], name: Any) -> SourceDriver | None:
    """The source driver of instrument `name`, if it names a usable instrument with one (reporting nothing)."""
    inst = instruments.get(name) if isinstance(name, str) else None
    return None if inst is None else registry.source(inst.driver)


def _unit_named_in(entry: dict) -> Unit:
    """The unit an axis's field names are in, when its instrument does not say: the first registered unit
    any of whose limit fields it has, else the first registered unit (volts)."""
    units = registry.source_units()
    for unit in units:
        if any(key in entry for key in unit.limit_fields().values() if key != "settle_s"):
            return unit
    return units[0]


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, (dict, list)):
        return f"a {'mapping' if isinstance(value, dict) else 'list'}"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    text = repr(value)
    return text if len(text) <= 80 else f"{text[:60]}... ({len(text)} characters)"


def _address_problem(address: str) -> str | None:
    from pyvisa import rname

    try:
        rname.parse_resource_name(address)
    except Exception as exc:  # InvalidResourceName, or a parser error on odd input
        return f"not a VISA resource string ({exc.__class__.__name__}); e.g. TCPIP::192.168.1.21::5025::SOCKET"
    return None


_SAMPLE_VALUES = {"channel": "1", "volts": 0.0125, "nplc": "1", "range": "10"}


def _template_problem(template: Any, allowed: set[str]) -> str | None:
    if not isinstance(template, str) or not template.strip():
        return f"must be a command string, found {_kind(template)}"
    if any(ord(c) < 0x20 or ord(c) == 0x7F for c in template):
        return "holds a control character (such as a line break), which would split it into other commands"
    try:
        names = {name for _, name, _, _ in string.Formatter().parse(template) if name is not None}
    except ValueError as exc:
        return f"not a valid template ({exc}); write a literal brace as {{{{ or }}}}"
    unknown = names - allowed
    if unknown:
        fields = ", ".join("{" + f + "}" for f in sorted(allowed)) or "none"
        return f"unknown field {{{sorted(unknown)[0]}}} (fields here: {fields})"
    for _, name, spec, _ in string.Formatter().parse(template):
        if name is not None and spec:
            if "{" in spec:
                return f"a field inside the format of {{{name}}}; write the format out, e.g. {{volts:.6f}}"
            if any(int(n) > TEMPLATE_NUMBER_MAX for n in re.findall(r"[0-9]+", spec)):
                return f"the format of {{{name}}} has a width or precision above {TEMPLATE_NUMBER_MAX}"
    try:
        template.format(**_SAMPLE_VALUES)
    except (ValueError, TypeError, KeyError, IndexError) as exc:
        return f"not a valid template ({exc})"
    return None
