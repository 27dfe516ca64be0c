"""The virtual lab for end-to-end CLI tests: a running lab, a station file at its ports, the audit log read back.

The lab runs in the test process (threads serving 127.0.0.1); the `nanofab` subprocess reaches it
through pyvisa-py sockets and pyserial's socket:// URL, as it would reach real instruments.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import re
from pathlib import Path
from typing import Any, Callable, Iterator

import yaml

from drivers.simulated.tip import SimulatedTip
from drivers.station import load_station
from drivers.virtual_lab import AMPLIFIER, VirtualLab

ROOT = Path(__file__).resolve().parents[2]
SHIPPED_STATION = ROOT / "profiles" / "station.virtual-lab.yaml"
TIMEOUT_MS = 300
"""Short instrument timeouts, so that a fault that hangs an instrument ends a test soon."""
SLEW_VOLTS_PER_S = 100.0
"""Faster than the shipped 10 V/s: a return from z = 14 Å (2.8 V) takes 28 ms of waiting, not 280."""
WIDE_TIP = 6.0
"""A strong tip (wide corridor): a fresh agent lifts the molecule in a few episodes."""


@contextlib.contextmanager
def running_lab(tip_strength: float = 1.0, seed: int = 0) -> Iterator[VirtualLab]:
    """The shipped virtual-lab station's instruments served on free ports of 127.0.0.1; stopped on exit."""
    lab = VirtualLab(load_station(SHIPPED_STATION), seed=seed, tip=SimulatedTip(strength=tip_strength)).start()
    try:
        yield lab
    finally:
        lab.close()


def write_station(lab: VirtualLab, path: Path, edit: Callable[[dict[str, Any]], None] | None = None) -> Path:
    """The shipped station file rewritten to the lab's ports (short timeouts, faster slew), then `edit`ed."""
    data = yaml.safe_load(SHIPPED_STATION.read_text())
    for name, address in lab.addresses.items():
        if name == AMPLIFIER:
            data["current_readout"]["amplifier"]["port"] = address
        else:
            data["instruments"][name]["address"] = address
            data["instruments"][name]["timeout_ms"] = TIMEOUT_MS
    for axis in data["axes"].values():
        axis["max_slew_volts_per_s"] = SLEW_VOLTS_PER_S
    if edit is not None:
        edit(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def axis_channels(station_path: Path) -> dict[str, Any]:
    """Per axis of a station file: its AxisConfig (instrument, channel, limits)."""
    return dict(load_station(station_path).axes)


_VOLTS_WRITE = re.compile(r"^:SOUR(\d):VOLT (\S+)$")


def voltage_writes_in_audit(path: Path) -> dict[str, list[float]]:
    """Per channel (`instrument:channel`), the voltages the audit log says were written, in order."""
    writes: dict[str, list[float]] = {}
    for line in Path(path).read_text().splitlines():
        _, instrument, command = line.split("\t", 2)
        match = _VOLTS_WRITE.match(command)
        if match:
            writes.setdefault(f"{instrument}:{match.group(1)}", []).append(float(match.group(2)))
    return writes


AUDIT_RESOLUTION_S = 1e-6
"""The audit log's timestamps are ISO 8601 to the microsecond (drivers/audit.py)."""


def timed_voltage_writes_in_audit(path: Path) -> dict[str, list[tuple[float, float]]]:
    """Per channel (`instrument:channel`), (time in s, volts) of each voltage write in the audit log, in order."""
    writes: dict[str, list[tuple[float, float]]] = {}
    for line in Path(path).read_text().splitlines():
        stamp, instrument, command = line.split("\t", 2)
        match = _VOLTS_WRITE.match(command)
        if match:
            writes.setdefault(f"{instrument}:{match.group(1)}", []).append(
                (dt.datetime.fromisoformat(stamp).timestamp(), float(match.group(2))))
    return writes


def voltage_writes_seen_by_lab(lab: VirtualLab) -> dict[str, list[float]]:
    """Per channel (`instrument:channel`), the voltage levels the lab received, in order."""
    writes: dict[str, list[float]] = {}
    for name, line in list(lab.received):
        match = _VOLTS_WRITE.match(line)
        if match:
            writes.setdefault(f"{name}:{match.group(1)}", []).append(float(match.group(2)))
    return writes


def output_history(lab: VirtualLab) -> dict[str, list[float]]:
    """From now on, per channel, every level its output takes (the lab's side: refused writes change nothing)."""
    history: dict[str, list[float]] = {a.channel_id: [] for a in lab.base_station.axes.values()}
    moved = lab.junction.tip_moved

    def record(position):
        for channel, volts in outputs(lab).items():
            if not history[channel] or history[channel][-1] != volts:
                history[channel].append(volts)
        moved(position)

    lab.junction.tip_moved = record  # called, under the lab's lock, at every change of any output
    return history


def assert_within_envelope(writes: dict[str, list[float]], station_path: Path, steps=True, left_behind=()) -> None:
    """No write beyond a channel's limits, (`steps`) none a step above its maximum, the last 0 V but `left_behind`."""
    axes = axis_channels(station_path)
    assert set(writes) == {a.channel_id for a in axes.values()}, writes.keys()
    for axis in axes.values():
        limits, last = axis.limits, 0.0
        for volts in writes[axis.channel_id]:
            assert limits.minimum - 1e-9 <= volts <= limits.maximum + 1e-9, (axis.channel_id, volts)
            if steps:
                assert abs(volts - last) <= limits.max_step + 1e-6, (axis.channel_id, last, volts)  # 7 digits
            last = volts
        if axis.channel_id not in left_behind:
            assert last == 0.0, (axis.channel_id, writes[axis.channel_id][-5:])


def outputs(lab: VirtualLab) -> dict[str, float]:
    """What each offset channel of the lab puts out now, V."""
    return {a.channel_id: lab.output_volts(a.instrument, a.channel) for a in lab.base_station.axes.values()}


def audit_logs(profiles: Path, tip: str) -> list[Path]:
    """The audit logs of a tip's runs, oldest first."""
    return sorted((profiles / "tips" / tip / "runs").glob("*/audit.log"))
