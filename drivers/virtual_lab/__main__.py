"""`python -m drivers.virtual_lab [--port N] [--station FILE]`: serve a virtual lab until Ctrl-C."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from drivers.errors import StationError
from drivers.simulated.tip import SimulatedTip
from drivers.station import load_station
from drivers.virtual_lab.lab import serve

DEFAULT_STATION = Path(__file__).resolve().parents[2] / "profiles" / "station.virtual-lab.yaml"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drivers.virtual_lab", description=__doc__)
    parser.add_argument("--port", type=int, default=5025,
                        help="first port; the instruments take consecutive ports (0: free ports). Default 5025, "
                             "the ports of profiles/station.virtual-lab.yaml")
    parser.add_argument("--station", type=Path, default=DEFAULT_STATION, help="the station whose instruments to emulate")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated junction's noise")
    parser.add_argument("--tip-strength", type=float, default=1.0, help="tip strength of the simulated corridor")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if not 0 <= args.port <= 65535:
        parser.error(f"--port {args.port}: not a port number (0 to 65535)")
    try:
        station = load_station(args.station)
    except StationError as exc:
        print(exc, file=sys.stderr)
        return 2
    try:
        serve(station, args.port, out=lambda line: print(line, flush=True), seed=args.seed,
              tip=SimulatedTip(strength=args.tip_strength))
    except (OSError, ValueError) as exc:
        print(f"virtual lab: cannot start ({exc}); try another --port, or --port 0", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
