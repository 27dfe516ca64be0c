"""The virtual Nanonis controller: its TCP programming interface on 127.0.0.1, coupled to the simulated junction.

    with VirtualNanonis(tip=SimulatedTip(strength=6.0)).start() as controller:
        station = controller.station(load_station("profiles/station.virtual-nanonis.yaml"))

By hand: `python -m drivers.virtual_nanonis --port 6501` serves the port of the shipped station file.
"""

from drivers.virtual_nanonis.controller import DEFAULT_ORIGIN_M, FAULTS, Fault, VirtualNanonis

__all__ = ["DEFAULT_ORIGIN_M", "FAULTS", "Fault", "VirtualNanonis"]
