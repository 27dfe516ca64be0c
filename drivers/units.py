"""The units a setpoint source may take, and how the station file names an axis's fields in each.

An axis's limits are written in the unit of the instrument that carries it, and their fields are named
after that unit: an axis on a voltage source takes `min_volts`, `max_volts`, `max_step_volts`,
`max_slew_volts_per_s` and its piezo calibration `angstrom_per_volt`; an axis on an instrument that takes
metres would take `min_metres`, `max_metres`, `max_step_metres` and `max_slew_metres_per_s`. A unit of
length needs no calibration (a metre is 1e10 Å whatever the piezo), so such an axis takes no
`angstrom_per_...` field. `settle_s` is in seconds in every unit.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Unit:
    """One unit of setpoints: how messages write it, how station fields are named after it."""

    symbol: str
    """As messages write a level in it: "V" in "+0.3 V"; it is also the envelope's `ChannelLimits.unit`."""
    plural: str
    """In the limit fields' names: min_volts, max_step_metres."""
    singular: str
    """In the calibration's name: angstrom_per_volt."""
    angstrom_per_unit: float | None = None
    """Å per unit for a unit of length (1e10 for metres); None where each axis is calibrated (volts)."""

    def limit_fields(self) -> dict[str, str]:
        """The station field of each `ChannelLimits` field, in the order the station reader reads them."""
        return {
            "minimum": f"min_{self.plural}",
            "maximum": f"max_{self.plural}",
            "max_step": f"max_step_{self.plural}",
            "max_slew_per_s": f"max_slew_{self.plural}_per_s",
            "settle_s": "settle_s",
        }

    @property
    def calibration_field(self) -> str | None:
        """The axis field giving Å per unit (angstrom_per_volt); None for a unit of length, which has its own."""
        return None if self.angstrom_per_unit is not None else f"angstrom_per_{self.singular}"


VOLTS = Unit("V", "volts", "volt")
METRES = Unit("m", "metres", "metre", angstrom_per_unit=1e10)
ANGSTROM = Unit("Å", "angstrom", "angstrom", angstrom_per_unit=1.0)
