"""The virtual lab: the preset instruments emulated on 127.0.0.1, for end-to-end runs without hardware.

    with VirtualLab(load_station("profiles/station.virtual-lab.yaml")).start() as lab:
        microscope = open_microscope(lab.station, audit_path=...)

By hand: `python -m drivers.virtual_lab --port 5025` serves the ports of the shipped virtual-lab station.
"""

from drivers.virtual_lab.lab import AMPLIFIER, FAULTS, Fault, VirtualLab

__all__ = ["AMPLIFIER", "FAULTS", "Fault", "VirtualLab"]
