import pytest

from drivers.current_readout import CurrentReadout
from drivers.protocols import JunctionReadout


class Voltmeter:
    name = "dmm"

    def __init__(self, volts):
        self.volts = volts
        self.closed = False

    def read_volts(self):
        return self.volts

    def close(self):
        self.closed = True


def test_current_is_amplifier_output_divided_by_gain():
    readout = CurrentReadout(Voltmeter(0.75), gain_volts_per_amp=1e9)
    assert readout.read_current() == pytest.approx(0.75e-9)


def test_inverting_amplifier_gain_gives_the_sign_back():
    assert CurrentReadout(Voltmeter(-0.5), -1e8).read_current() == pytest.approx(5e-9)


def test_there_is_no_frequency_shift_channel():
    assert CurrentReadout(Voltmeter(0.0), 1e9).read_frequency_shift() is None


def test_readout_satisfies_the_junction_readout_protocol_and_closes_its_dmm():
    meter = Voltmeter(0.0)
    readout = CurrentReadout(meter, 1e9)
    assert isinstance(readout, JunctionReadout)
    readout.close()
    assert meter.closed


@pytest.mark.parametrize("gain", [0.0, float("nan")])
def test_zero_or_missing_gain_is_refused(gain):
    with pytest.raises(ValueError, match="gain"):
        CurrentReadout(Voltmeter(0.0), gain)
