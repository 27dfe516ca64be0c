"""Several instruments' channels as one SetpointSource, so that one envelope guards every offset."""

from __future__ import annotations

import logging
from typing import Mapping

from drivers.protocols import SetpointSource

log = logging.getLogger(__name__)


class CompositeSource:
    """Channels named `instrument:channel`, each routed to its instrument's driver.

    Every instrument must take the same unit: one envelope has one unit, so that no limit in volts is
    ever applied to a channel in metres. `unit` is None only when there are no routes at all.
    """

    def __init__(self, routes: Mapping[str, tuple[SetpointSource, str]]):
        self._routes = dict(routes)
        self.channels = tuple(self._routes)
        self.instruments: list[SetpointSource] = []
        for source, _ in self._routes.values():
            if all(source is not known for known in self.instruments):
                self.instruments.append(source)
        units = list(dict.fromkeys(source.unit for source in self.instruments))
        if len(units) > 1:
            raise ValueError(f"the offset sources take different units ({', '.join(units)}); "
                             "one envelope needs one unit")
        self.unit = units[0] if units else None

    def write_setpoint(self, channel: str, level: float, confirm: bool = True) -> None:
        source, own = self._routes[channel]
        if confirm:
            source.write_setpoint(own, level)
        else:
            source.write_setpoint(own, level, confirm=False)

    def read_setpoint(self, channel: str) -> float:
        source, own = self._routes[channel]
        return source.read_setpoint(own)

    def close(self) -> None:
        """Close every instrument, even when one fails to close."""
        for source in self.instruments:
            try:
                source.close()
            except Exception as exc:
                log.warning("closing %s failed: %s", getattr(source, "name", source), exc)
