"""Helpers for the driver tests: the virtual-lab station made fast, the audit log read back."""

import dataclasses
import re
from pathlib import Path

from drivers.station import load_station

ROOT = Path(__file__).resolve().parents[2]
VIRTUAL_LAB_STATION = ROOT / "profiles" / "station.virtual-lab.yaml"
EXAMPLE_STATION = ROOT / "profiles" / "station.example.yaml"
SIM = Path(__file__).resolve().parent / "sim"
TIMEOUT_MS = 300


def fast_station(slew_volts_per_s: float = 1000.0, timeout_ms: int = TIMEOUT_MS):
    """The shipped virtual-lab station with short timeouts and a fast slew, so that tests take little time."""
    station = load_station(VIRTUAL_LAB_STATION)
    axes = {
        name: dataclasses.replace(axis, limits=dataclasses.replace(axis.limits, max_slew_per_s=slew_volts_per_s))
        for name, axis in station.axes.items()
    }
    instruments = {name: dataclasses.replace(inst, timeout_ms=timeout_ms) for name, inst in station.instruments.items()}
    return dataclasses.replace(station, axes=axes, instruments=instruments)


def read_audit(path):
    """The audit log as (time, instrument, command) rows."""
    return [tuple(line.split("\t", 2)) for line in Path(path).read_text().splitlines()]


VOLTS_WRITE = re.compile(r"^:SOUR(\d):VOLT (\S+)$")


def voltage_writes(path):
    """Per envelope channel (`instrument:channel`), the voltages written in order, with their times."""
    import datetime as dt

    writes = {}
    for stamp, instrument, command in read_audit(path):
        match = VOLTS_WRITE.match(command)
        if match:
            writes.setdefault(f"{instrument}:{match.group(1)}", []).append(
                (dt.datetime.fromisoformat(stamp).timestamp(), float(match.group(2)))
            )
    return writes
