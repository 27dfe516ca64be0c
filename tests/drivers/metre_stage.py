"""A driver of a stage that takes positions in metres, registered only by the tests that ask for it.

It is what a second kind of controller declares to plug in: a SetpointSource in metres and its registry
entry, and nothing in drivers/station.py or drivers/factory.py. It speaks a line protocol of its own:
`POS<channel> <metres>` sets a channel, `POS<channel>?` reads it back.
"""

from drivers.registry import SourceDriver
from drivers.transport import query_float
from drivers.units import METRES


class MetreStage:
    """A SetpointSource in m."""

    unit = "m"

    def __init__(self, transport, channels):
        self.transport = transport
        self.name = transport.name
        self.channels = tuple(channels)

    def write_setpoint(self, channel, level, confirm=True):
        self.transport.write(f"POS{channel} {level:.9e}")

    def read_setpoint(self, channel):
        return query_float(self.transport, f"POS{channel}?")

    def close(self):
        self.transport.close()


def open_stage(transport, config, axes, identity):
    return MetreStage(transport, [a.channel for a in axes])


DRIVER = SourceDriver("metre_stage", METRES, open_stage, label="stage", largest_level=5e-9)

STATION = {
    "instruments": {
        "stage": {"driver": "metre_stage", "address": "TCPIP::127.0.0.1::6501::SOCKET", "expected_idn": "STAGE"},
        "dmm": {"driver": "keysight_dmm", "address": "TCPIP::127.0.0.1::5027::SOCKET", "expected_idn": "34465A"},
    },
    "axes": {
        axis: {"instrument": "stage", "channel": axis, "min_metres": -2e-9, "max_metres": 2e-9,
               "max_step_metres": 1e-11, "max_slew_metres_per_s": 1e-9}
        for axis in "xyz"
    },
    "current_readout": {"dmm": "dmm", "nplc": 1, "range_volts": 10, "amplifier": {"gain_volts_per_amp": 1e9}},
}
"""A station whose three axes are on the stage, in metres."""
