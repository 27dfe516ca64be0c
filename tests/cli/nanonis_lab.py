"""The virtual Nanonis controller for end-to-end CLI tests: running, a station file at its port, the audit read back.

The controller runs in the test process (a thread serving 127.0.0.1); the `nanofab` subprocess reaches it
over TCP as it would reach the controller's programming interface.
"""

from __future__ import annotations

import contextlib
import re
from pathlib import Path
from typing import Iterator

import yaml

from drivers.simulated.tip import SimulatedTip
from drivers.station import load_station
from drivers.virtual_nanonis import VirtualNanonis

ROOT = Path(__file__).resolve().parents[2]
SHIPPED_STATION = ROOT / "profiles" / "station.virtual-nanonis.yaml"
TIMEOUT_MS = 300
SLEW_METRES_PER_S = 1e-6
"""Faster than the shipped 1e-7 m/s, so that a whole lift takes little more than the agent's own time."""
WIDE_TIP = 6.0


@contextlib.contextmanager
def running_controller(tip_strength: float = WIDE_TIP, seed: int = 0) -> Iterator[VirtualNanonis]:
    """A virtual Nanonis controller on a free port of 127.0.0.1; stopped on exit."""
    with VirtualNanonis(tip=SimulatedTip(strength=tip_strength), seed=seed).start() as controller:
        yield controller


def write_station(controller: VirtualNanonis, path: Path) -> Path:
    """The shipped virtual-Nanonis station at the controller's port, with a short timeout and a fast slew."""
    data = yaml.safe_load(SHIPPED_STATION.read_text())
    data["controller"].update(port=controller.port, timeout_ms=TIMEOUT_MS)
    for axis in data["axes"].values():
        axis["max_slew_metres_per_s"] = SLEW_METRES_PER_S
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


_MOVE = re.compile(r"^(FolMe\.XYPosSet X=(\S+) Y=(\S+) wait=\d|ZCtrl\.ZPosSet Z=(\S+))( \(no response asked\))?$")


def offsets_in_audit(path: Path, origin_m) -> dict[str, list[float]]:
    """Per channel (X, Y, Z), the offsets from the origin, in m, of every move the audit log says was sent."""
    x0, y0, z0 = origin_m
    moves: dict[str, list[float]] = {"X": [], "Y": [], "Z": []}
    for line in Path(path).read_text().splitlines():
        _, _, command = line.split("\t", 2)
        match = _MOVE.match(command)
        if match is None:
            continue
        if match.group(4) is None:
            moves["X"].append(float(match.group(2)) - x0)
            moves["Y"].append(float(match.group(3)) - y0)
        else:
            moves["Z"].append(float(match.group(4)) - z0)
    return moves


def positions_taken(controller: VirtualNanonis) -> list[tuple[float, float, float]]:
    """From now on, every position (Å from the origin) the controller puts the tip at."""
    history: list[tuple[float, float, float]] = []
    moved = controller.junction.tip_moved

    def record(position):
        history.append(tuple(position))
        moved(position)

    controller.junction.tip_moved = record  # called under the controller's lock at every move
    return history


def assert_within_limits(moves: dict[str, list[float]], station_path: Path) -> None:
    """No move sent beyond any axis's limits (within the rounding of a float32 Z)."""
    station = load_station(station_path)
    for axis in station.axes.values():
        limits = axis.limits
        for level in moves[axis.channel]:
            assert limits.minimum - 1e-14 <= level <= limits.maximum + 1e-14, (axis.channel, level)


def assert_steps_within(history: list[tuple[float, float, float]], station_path: Path) -> None:
    """No position the tip took is more than an axis's max step from the one before, from the origin on."""
    station = load_station(station_path)
    steps = [station.axes[a].limits.max_step * 1e10 for a in ("x", "y", "z")]
    last = (0.0, 0.0, 0.0)
    for position in history:
        for i in range(3):
            assert abs(position[i] - last[i]) <= steps[i] * (1 + 1e-6) + 1e-4, (i, last, position)
        last = position
