"""`python -m drivers.virtual_nanonis [--port N]`: serve a virtual Nanonis controller until Ctrl-C."""

from __future__ import annotations

import argparse
import logging
import sys

from drivers.simulated.tip import SimulatedTip
from drivers.virtual_nanonis.controller import serve

DEFAULT_PORT = 6501
"""The port of profiles/station.virtual-nanonis.yaml (and the controller's first default port)."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drivers.virtual_nanonis", description=__doc__)
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help="the port on 127.0.0.1 (0: a free port). Default 6501, that of "
                             "profiles/station.virtual-nanonis.yaml")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated junction's noise")
    parser.add_argument("--tip-strength", type=float, default=1.0, help="tip strength of the simulated corridor")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if not 0 <= args.port <= 65535:
        parser.error(f"--port {args.port}: not a port number (0 to 65535)")
    try:
        serve(args.port, out=lambda line: print(line, flush=True), seed=args.seed,
              tip=SimulatedTip(strength=args.tip_strength))
    except (OSError, ValueError) as exc:
        print(f"virtual Nanonis: cannot start ({exc}); try another --port, or --port 0", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
