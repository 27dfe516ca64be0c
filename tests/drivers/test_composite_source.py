import pytest

from drivers.composite_source import CompositeSource
from drivers.protocols import SetpointSource


class Source:
    unit = "V"

    def __init__(self, name, fail_close=False):
        self.name = name
        self.volts = {}
        self.closed = False
        self.fail_close = fail_close

    def write_setpoint(self, channel, volts):
        self.volts[channel] = volts

    def read_setpoint(self, channel):
        return self.volts.get(channel, 0.0)

    def close(self):
        self.closed = True
        if self.fail_close:
            raise OSError("gone")


def test_channels_are_routed_to_their_instruments():
    xy, z = Source("xy"), Source("z")
    composite = CompositeSource({"xy:1": (xy, "1"), "xy:2": (xy, "2"), "z:1": (z, "1")})
    assert isinstance(composite, SetpointSource)
    assert composite.channels == ("xy:1", "xy:2", "z:1")
    composite.write_setpoint("xy:2", 0.5)
    composite.write_setpoint("z:1", -0.1)
    assert xy.volts == {"2": 0.5} and z.volts == {"1": -0.1}
    assert composite.read_setpoint("xy:2") == 0.5


def test_close_closes_every_instrument_once_even_if_one_fails():
    xy, z = Source("xy", fail_close=True), Source("z")
    composite = CompositeSource({"xy:1": (xy, "1"), "xy:2": (xy, "2"), "z:1": (z, "1")})
    assert composite.instruments == [xy, z]
    composite.close()
    assert xy.closed and z.closed


def test_unknown_channel_is_a_key_error():
    with pytest.raises(KeyError):
        CompositeSource({}).write_setpoint("q:1", 0.0)


def test_the_composite_takes_its_instruments_unit_and_refuses_a_mix_of_units():
    xy, z = Source("xy"), Source("z")
    assert CompositeSource({"xy:1": (xy, "1"), "z:1": (z, "1")}).unit == "V"
    z.unit = "m"
    with pytest.raises(ValueError, match=r"different units \(V, m\); one envelope needs one unit"):
        CompositeSource({"xy:1": (xy, "1"), "z:1": (z, "1")})
