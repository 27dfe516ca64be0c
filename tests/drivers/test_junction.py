import numpy as np

from drivers.factory import SimulatedStation, open_microscope
from drivers.protocols import JunctionReadout, Positioner
from drivers.simulated.junction import SimulatedJunction
from drivers.simulated.tip import SimulatedTip


def readings(junction, n=400):
    return np.array([junction.current() for _ in range(n)])


def test_the_simulated_microscope_satisfies_both_contracts():
    microscope = open_microscope(SimulatedStation())
    assert isinstance(microscope.positioner, Positioner)
    assert isinstance(microscope.readout, JunctionReadout)
    assert microscope.readout.read_frequency_shift() is None


def test_bonded_current_falls_smoothly_with_z_with_about_ten_percent_noise():
    junction = SimulatedJunction(SimulatedTip(), seed=0)
    at_origin = readings(junction)
    assert 0.5e-9 < np.median(at_origin) < 2e-9  # nA at the origin
    assert 0.07 < np.std(np.log(at_origin)) < 0.13
    junction.tip_moved((0.0, 0.0, 1.5))
    assert junction.bonded
    higher = readings(junction)
    assert 0.4 < np.median(higher) / np.median(at_origin) < 0.9


def test_after_a_rupture_the_current_is_at_least_30_times_lower_and_the_bond_reforms_at_the_origin():
    junction = SimulatedJunction(SimulatedTip(), seed=1)
    junction.tip_moved((0.0, 0.0, 2.0))
    before = np.median(readings(junction))
    junction.tip_moved((0.0, 0.0, 2.3))  # straight up ruptures near 2.1 Å
    assert not junction.bonded
    after = np.median(readings(junction))
    assert before / after > 30
    junction.tip_moved((0.0, 0.0, 1.0))
    assert not junction.bonded  # the molecule is back in the layer, not on the tip
    junction.tip_moved((0.0, 0.0, 0.0))
    assert junction.bonded


def test_the_same_seed_gives_the_same_readings():
    a = SimulatedJunction(SimulatedTip(), seed=5)
    b = SimulatedJunction(SimulatedTip(), seed=5)
    assert np.array_equal(readings(a, 50), readings(b, 50))


def test_moves_through_the_simulated_microscope_go_through_the_envelope():
    microscope = open_microscope(SimulatedStation())
    microscope.positioner.move_to((0.3, 0.0, 0.1))
    source = microscope.sources[0]
    limits = microscope.positioner.envelope.limits
    last = {ch: 0.0 for ch in source.channels}
    for channel, volts in source.writes:
        assert abs(volts - last[channel]) <= limits[channel].max_step + 1e-12
        last[channel] = volts
    assert microscope.positioner.read_back() == microscope.positioner.position()
    microscope.close()
    assert microscope.positioner.read_back() == (0.0, 0.0, 0.0)
