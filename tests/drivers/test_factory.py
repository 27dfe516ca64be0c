import dataclasses
import time

import pytest

import drivers.factory as factory
from drivers.errors import InstrumentError, LimitError
from drivers.factory import ConnectedMicroscope, SimulatedStation, open_microscope
from drivers.protocols import JunctionReadout, Microscope, Positioner
from drivers.station import load_station
from labtools import EXAMPLE_STATION, read_audit


def wait_until(condition, seconds=1.0):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_simulated_station_still_opens_the_simulated_microscope():
    with open_microscope(SimulatedStation(seed=1)) as microscope:
        assert microscope.simulated
        microscope.positioner.move_to((0.0, 0.0, 0.5))
    assert microscope.positioner.position() == (0.0, 0.0, 0.0)


def test_unsupported_station_is_a_type_error():
    with pytest.raises(TypeError, match="unsupported station dict"):
        open_microscope({})


def test_dry_run_opens_nothing_logs_every_command_and_ends_at_zero(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a dry run opened a connection")

    monkeypatch.setattr(factory, "resource_manager", refuse)
    monkeypatch.setattr(factory, "VisaTransport", refuse)
    monkeypatch.setattr(factory, "SerialTransport", refuse)
    audit = tmp_path / "run" / "audit.log"
    microscope = open_microscope(load_station(EXAMPLE_STATION), audit_path=audit, dry_run=True, sleep=lambda s: None)
    assert isinstance(microscope.positioner, Positioner) and isinstance(microscope.readout, JunctionReadout)
    assert not microscope.simulated and microscope.description.startswith("dry run of station")
    assert microscope.readout.read_current() == pytest.approx(1e-9)
    microscope.positioner.move_to((0.0, 0.0, 0.5))
    assert microscope.positioner.position() == pytest.approx((0.0, 0.0, 0.5))
    microscope.close()
    rows = read_audit(audit)
    assert all(instrument.endswith("(dry run)") for _, instrument, _ in rows)
    commands = [(i.split()[0], c) for _, i, c in rows]
    assert ("amplifier", "SENS 9") in commands
    assert ("piezo_z", ":SOUR1:VOLT 1.000000E-01") in commands
    assert [c for i, c in commands if i == "piezo_z" and c.startswith(":SOUR1:VOLT ")][-1] == ":SOUR1:VOLT 0.000000E+00"
    assert microscope.settings["amplifier"]["gain_volts_per_amp"] == pytest.approx(1e9)
    assert microscope.settings["identities"]["dmm"] == "34465A (dry run)"


def test_failed_identity_check_closes_every_connection_already_opened(lab, tmp_path):
    station = lab.station
    wrong = dataclasses.replace(station.instruments["dmm"], expected_idn="34470A")
    station = dataclasses.replace(station, instruments={**station.instruments, "dmm": wrong})
    with pytest.raises(InstrumentError, match="dmm: .IDN. answered .*34465A.*which does not contain '34470A'"):
        open_microscope(station, audit_path=tmp_path / "audit.log")
    assert wait_until(lambda: sum(lab.open_connections().values()) == 0)
    assert lab.output_volts("piezo_z", 1) == 0.0


def test_output_left_outside_its_limits_is_refused_at_connect_and_nothing_moves(lab, tmp_path):
    lab.set_output("piezo_z", 1, 4.5, on=True)
    with pytest.raises(LimitError, match=r"channel piezo_z:1 is at \+4\.5 V, outside its limits"):
        open_microscope(lab.station, audit_path=tmp_path / "audit.log")
    assert lab.output_volts("piezo_z", 1) == 4.5
    writes = [c for _, i, c in read_audit(tmp_path / "audit.log") if i == "piezo_z" and c.startswith(":SOUR1:VOLT ")]
    assert writes == []
    assert wait_until(lambda: sum(lab.open_connections().values()) == 0)


def test_close_releases_every_instrument_even_when_one_fails():
    released = []

    class Positioner:
        def return_to_origin(self):
            released.append("origin")

    class Source:
        def close(self):
            raise OSError("gone")

    microscope = ConnectedMicroscope(Positioner(), None, "test", False, sources=[Source()],
                            closers=[lambda: released.append("dmm"), lambda: released.append("audit")])
    microscope.close()
    assert released == ["origin", "dmm", "audit"]


def test_dry_run_of_generic_instruments_reads_through_their_templates(tmp_path):
    import yaml

    data = yaml.safe_load(EXAMPLE_STATION.read_text())
    data["instruments"]["dmm"] = {
        "driver": "generic_scpi_dmm", "address": "GPIB0::9::INSTR", "expected_idn": "DV-1",
        "commands": {"setup": ["RANGE {range}"], "read_volts": "MEAS:VOLT?", "error_query": "ERR?"},
    }
    data["current_readout"].update(nplc=2, amplifier={"gain_volts_per_amp": 1e8})
    path = tmp_path / "station.yaml"
    path.write_text(yaml.safe_dump(data))
    with open_microscope(load_station(path), audit_path=tmp_path / "audit.log", dry_run=True) as microscope:
        assert microscope.readout.read_current() == pytest.approx(1e-9)
    commands = [c for _, i, c in read_audit(tmp_path / "audit.log") if i == "dmm (dry run)"]
    assert commands == ["*IDN?", "RANGE 10", "ERR?", "MEAS:VOLT?"]


def test_a_dry_run_on_a_driver_in_metres_moves_it_in_metres_within_its_envelope(tmp_path, metre_stage):
    import yaml

    path = tmp_path / "station.yaml"
    path.write_text(yaml.safe_dump(metre_stage.STATION))
    audit = tmp_path / "audit.log"
    with open_microscope(load_station(path), audit_path=audit, dry_run=True, sleep=lambda s: None) as microscope:
        microscope.positioner.move_to((0.0, 0.0, 0.5))  # 0.5 Å: 5 steps of 0.1 Å
        assert microscope.positioner.read_back() == pytest.approx((0.0, 0.0, 0.5))
        with pytest.raises(LimitError, match=r"channel stage:z to \+3e-09 m is outside its limits \[-2e-09, 2e-09\] m"):
            microscope.positioner.move_to((0.0, 0.0, 30.0))
    z_writes = [c for _, i, c in read_audit(audit) if i == "stage (dry run)" and c.startswith("POSz ")]
    assert z_writes == [f"POSz {k * 1e-11:.9e}" for k in (1, 2, 3, 4, 5, 4, 3, 2, 1)] + ["POSz 0.000000000e+00"]


def test_an_opened_microscope_is_what_the_engine_and_calibrate_program_against():
    with open_microscope(SimulatedStation()) as microscope:
        assert isinstance(microscope, Microscope)
        assert isinstance(microscope.positioner, Positioner) and isinstance(microscope.readout, JunctionReadout)
    assert not isinstance(object(), Microscope)  # the Protocol asks for its members
