"""Several instruments' channels as one VoltageSource, so that one envelope guards every offset."""

from __future__ import annotations

import logging
from typing import Mapping

from drivers.protocols import VoltageSource

log = logging.getLogger(__name__)


class CompositeSource:
    """Channels named `instrument:channel`, each routed to its instrument's driver."""

    def __init__(self, routes: Mapping[str, tuple[VoltageSource, str]]):
        self._routes = dict(routes)
        self.channels = tuple(self._routes)
        self.instruments: list[VoltageSource] = []
        for source, _ in self._routes.values():
            if all(source is not known for known in self.instruments):
                self.instruments.append(source)

    def write_voltage(self, channel: str, volts: float, confirm: bool = True) -> None:
        source, own = self._routes[channel]
        if confirm:
            source.write_voltage(own, volts)
        else:
            source.write_voltage(own, volts, confirm=False)

    def read_voltage(self, channel: str) -> float:
        source, own = self._routes[channel]
        return source.read_voltage(own)

    def close(self) -> None:
        """Close every instrument, even when one fails to close."""
        for source in self.instruments:
            try:
                source.close()
            except Exception as exc:
                log.warning("closing %s failed: %s", getattr(source, "name", source), exc)
