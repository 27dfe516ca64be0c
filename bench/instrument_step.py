"""Time one episode step through the virtual lab: one action through PiezoPositioner, then one current reading.

    python bench/instrument_step.py [--steps 500] [--station profiles/station.virtual-lab.yaml] [--in-process]
    python bench/instrument_step.py --nanonis [--steps 500] [--station profiles/station.virtual-nanonis.yaml]

The lab runs in its own process (`python -m drivers.virtual_lab --port 0`), as an instrument would:
in this process its threads would contend for the GIL with the client and add milliseconds of jitter.
Everything real instruments would see goes over pyvisa + pyvisa-py sockets and pyserial on 127.0.0.1:
B2900 writes each confirmed through its error queue, DMM READ?, the audit log written to a temporary
folder. Reported: the step time, the part of it that is the envelope's mandated waits (slew pacing
and settle, set by the station's limits), and the rest, which is what the instrument path adds; the
simulated microscope's step as a reference.

With --nanonis the step goes through the virtual Nanonis controller instead (`python -m drivers.virtual_nanonis
--port 0`, its own process): over one TCP socket, ZCtrl.OnOffGet before the Z move, ZCtrl.ZPosSet, then
Current.Get, each answered with its error status; the envelope's waits are those of the station's slew in m/s.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import selectors
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drivers.factory import SimulatedStation, open_microscope  # noqa: E402
from drivers.station import load_station  # noqa: E402
from drivers.virtual_lab import AMPLIFIER, VirtualLab  # noqa: E402
from drivers.virtual_nanonis import VirtualNanonis  # noqa: E402

ACTION_ANGSTROM = 0.1  # one agent action: a 0.1 Å move along one axis


@contextlib.contextmanager
def lab_in_a_process(station_path: Path):
    """The station at the addresses of a virtual lab started in a child process (stopped afterwards)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "drivers.virtual_lab", "--port", "0", "--station", str(station_path)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        output = _started(process, b"Ctrl-C to stop")
        addresses = dict(line.split(": ", 1) for line in output.splitlines() if ": " in line)
        amplifier = addresses.pop(AMPLIFIER, None)
        station = load_station(station_path)
        yield station.with_addresses({n: a for n, a in addresses.items() if n in station.instruments}, amplifier)
    finally:
        process.terminate()
        process.wait(timeout=10)
        process.stdout.close()


@contextlib.contextmanager
def lab_in_this_process(station_path: Path):
    with VirtualLab(load_station(station_path)).start() as lab:
        yield lab.station


def _started(process: subprocess.Popen, until: bytes) -> str:
    """What a child server printed until it said `until` (it is then serving)."""
    output, selector = b"", selectors.DefaultSelector()
    selector.register(process.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + 20.0
    while until not in output:
        if time.monotonic() > deadline or process.poll() is not None:
            raise SystemExit(f"the virtual server did not start: {output.decode()!r}")
        if selector.select(timeout=0.5):
            output += os.read(process.stdout.fileno(), 4096)
    return output.decode()


@contextlib.contextmanager
def controller_in_a_process(station_path: Path):
    """The Nanonis station at the port of a virtual controller started in a child process (stopped afterwards)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "drivers.virtual_nanonis", "--port", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        output = _started(process, b"Ctrl-C to stop")
        port = int(next(line for line in output.splitlines() if line.startswith("nanonis: ")).rsplit(":", 1)[1])
        yield load_station(station_path).with_controller(port=port)
    finally:
        process.terminate()
        process.wait(timeout=10)
        process.stdout.close()


@contextlib.contextmanager
def controller_in_this_process(station_path: Path):
    with VirtualNanonis().start() as controller:
        yield load_station(station_path).with_controller(port=controller.port)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def run_steps(microscope, steps: int, slept: list[float]) -> tuple[list[float], list[float]]:
    """Step times and the waits inside them, in s: z up and down between 0.5 and 1.5 Å, one reading per step."""
    z, direction = 0.5, 1
    microscope.positioner.move_to((0.0, 0.0, z))
    totals, waits = [], []
    for _ in range(steps):
        if not 0.5 <= z + direction * ACTION_ANGSTROM <= 1.5 + 1e-9:
            direction = -direction
        z += direction * ACTION_ANGSTROM
        slept.clear()
        start = time.perf_counter()
        microscope.positioner.move_to((0.0, 0.0, z))
        microscope.readout.read_current()
        totals.append(time.perf_counter() - start)
        waits.append(sum(slept))
    return totals, waits


def report(label: str, values_s: list[float]) -> str:
    ms = [v * 1e3 for v in values_s]
    return f"{label:<42} median {statistics.median(ms):7.3f} ms   p95 {percentile(ms, 0.95):7.3f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--station", type=Path, help="default: profiles/station.virtual-lab.yaml, or with --nanonis "
                                                     "profiles/station.virtual-nanonis.yaml")
    parser.add_argument("--in-process", action="store_true", help="run the lab in this process (GIL jitter included)")
    parser.add_argument("--nanonis", action="store_true", help="through the virtual Nanonis controller, not the VISA lab")
    args = parser.parse_args()
    if args.station is None:
        args.station = ROOT / "profiles" / ("station.virtual-nanonis.yaml" if args.nanonis else "station.virtual-lab.yaml")

    slept: list[float] = []

    def sleep(seconds: float) -> None:  # counts the time actually slept: the OS may oversleep
        start = time.perf_counter()
        time.sleep(seconds)
        slept.append(time.perf_counter() - start)

    station = load_station(args.station)
    if args.nanonis:
        lab = controller_in_this_process if args.in_process else controller_in_a_process
    else:
        lab = lab_in_this_process if args.in_process else lab_in_a_process
    with lab(args.station) as lab_station, tempfile.TemporaryDirectory() as folder:
        with open_microscope(lab_station, audit_path=Path(folder) / "audit.log", sleep=sleep) as microscope:
            run_steps(microscope, 20, slept)  # warm-up
            totals, waits = run_steps(microscope, args.steps, slept)
    io = [t - w for t, w in zip(totals, waits)]

    with open_microscope(SimulatedStation()) as simulated:
        sim_totals, _ = run_steps(simulated, args.steps, [])

    z = station.axes["z"].limits
    where = "in this process" if args.in_process else "in its own process"
    name = "virtual Nanonis controller" if args.nanonis else "virtual lab"
    print(f"{name} {where}; one episode step ({ACTION_ANGSTROM} Å in z + one current reading), {args.steps} steps, "
          f"z: {z.max_step:g} {z.unit}/write at {z.max_slew_per_s:g} {z.unit}/s, settle {z.settle_s:g} s")
    print(report(f"{name}, whole step", totals))
    print(report("  of which envelope waits (slew, settle)", waits))
    print(report("  of which instrument I/O", io))
    print(report("simulated microscope, whole step", sim_totals))


if __name__ == "__main__":
    main()
