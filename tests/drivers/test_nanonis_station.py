"""A station that is one Nanonis controller: the `controller` section, its axes in metres, one line per bad field."""

import copy
from pathlib import Path

import pytest
import yaml

from drivers.errors import StationError
from drivers.station import ControllerStation, load_station

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "profiles" / "station.nanonis.example.yaml"
VIRTUAL = ROOT / "profiles" / "station.virtual-nanonis.yaml"
GOOD = yaml.safe_load(VIRTUAL.read_text())


def write(tmp_path, data):
    path = tmp_path / "station.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def problems_of(tmp_path, data):
    path = write(tmp_path, data)
    with pytest.raises(StationError) as caught:
        load_station(path)
    return [line.removeprefix(f"{path}: ") for line in caught.value.problems]


@pytest.mark.parametrize("path", [EXAMPLE, VIRTUAL], ids=["example", "virtual"])
def test_the_shipped_nanonis_stations_load_as_one_controller_with_its_axes_in_metres(path):
    station = load_station(path)
    assert isinstance(station, ControllerStation)
    assert station.controller.driver == "nanonis"
    assert [a.channel for a in station.axes.values()] == ["X", "Y", "Z"]
    assert all(a.instrument == "nanonis" and a.limits.unit == "m" and a.angstrom_per_unit == 1e10
               for a in station.axes.values())


def test_the_port_and_the_timeout_have_defaults_and_only_the_host_is_required(tmp_path):
    data = copy.deepcopy(GOOD)
    data["controller"] = {"driver": "nanonis", "host": "192.168.10.5"}
    config = load_station(write(tmp_path, data)).controller.config
    assert (config.host, config.port, config.timeout_ms) == ("192.168.10.5", 6501, 2000)
    assert isinstance(config.port, int) and isinstance(config.timeout_ms, int)


def test_every_bad_field_of_a_controller_station_is_one_line(tmp_path):
    data = copy.deepcopy(GOOD)
    data["instruments"] = {}
    data["current_readout"] = {"dmm": "dmm"}
    data["controller"].update(port=70000, timeout_ms=0.5, speed=3)
    data["axes"]["x"]["instrument"] = "spm"
    data["axes"]["y"]["max_volts"] = data["axes"]["y"].pop("max_metres")
    data["axes"]["z"]["min_metres"] = 1e-10
    assert problems_of(tmp_path, data) == [
        "instruments: a station with a controller has none: the controller positions the tip and reads the current; "
        "remove it",
        "current_readout: a station with a controller has none: the controller positions the tip and reads the "
        "current; remove it",
        "controller.speed: unknown field (expected one of driver, host, port, timeout_ms)",
        "controller.port: must be a port number, 1 to 65535, found 70000",
        "controller.timeout_ms: must be a whole number of ms between 1 and 60000, found 0.5",
        "axes.x.instrument: a controller's axis is its own (no instrument or channel); remove it",
        "axes.y.max_volts: unknown field (expected one of instrument, channel, min_metres, max_metres, "
        "max_step_metres, max_slew_metres_per_s, settle_s)",
        "axes.y.max_metres: missing",
        "axes.z.min_metres: must be <= 0 m: the limits must include 0 m, the origin (found 1e-10)",
    ]


def test_an_unknown_controller_driver_and_a_missing_host_are_named(tmp_path):
    data = copy.deepcopy(GOOD)
    data["controller"] = {"driver": "rhk"}
    assert problems_of(tmp_path, data) == ["controller.driver: unknown controller driver 'rhk' (expected nanonis)"]
    data["controller"] = {"driver": "nanonis"}
    assert problems_of(tmp_path, data) == ["controller.host: missing"]


def test_a_step_the_controller_could_not_make_within_its_timeout_is_refused(tmp_path):
    data = copy.deepcopy(GOOD)
    data["controller"]["timeout_ms"] = 100
    data["axes"]["x"]["max_slew_metres_per_s"] = 5e-10  # 3e-11 m at 5e-10 m/s: 60 ms, beyond half of 100 ms
    assert problems_of(tmp_path, data) == [
        "axes.x.max_slew_metres_per_s: too slow for the controller's timeout: one step (3e-11 m) takes 0.06 s at it, "
        "more than half of timeout_ms (100 ms); give a faster slew, a smaller step or a longer timeout"]


def test_a_nanonis_named_as_an_instrument_is_sent_to_the_controller_section(tmp_path):
    from labtools import VIRTUAL_LAB_STATION

    data = yaml.safe_load(VIRTUAL_LAB_STATION.read_text())
    data["instruments"]["piezo_z"]["driver"] = "nanonis"
    problems = problems_of(tmp_path, data)
    assert problems[0] == ("instruments.piezo_z.driver: nanonis is an SPM controller, which is the whole station: "
                           "name it under controller (driver: nanonis), in place of instruments and current_readout")
