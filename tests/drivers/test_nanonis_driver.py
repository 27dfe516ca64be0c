"""The Nanonis driver through the factory against the virtual controller: origin, offsets, refusals, faults, dry run."""

import time
from pathlib import Path

import pytest

from drivers import registry
from drivers.errors import InstrumentError
from drivers.factory import open_microscope
from drivers.nanonis import ControllerError, ZControllerOnError
from drivers.protocols import JunctionReadout, Positioner
from drivers.safety import LeftBehindError
from drivers.simulated.tip import SimulatedTip
from drivers.station import ControllerStation, load_station
from drivers.virtual_nanonis import VirtualNanonis
from labtools import read_audit

ROOT = Path(__file__).resolve().parents[2]
VIRTUAL_STATION = ROOT / "profiles" / "station.virtual-nanonis.yaml"
TIMEOUT_MS = 300
SET_COMMANDS = ("FolMe.XYPosSet", "FolMe.SpeedSet", "ZCtrl.ZPosSet", "ZCtrl.OnOffSet", "ZCtrl.Withdraw")


@pytest.fixture
def controller():
    with VirtualNanonis(tip=SimulatedTip(strength=6.0)).start() as running:
        yield running


def station_of(controller) -> ControllerStation:
    return load_station(VIRTUAL_STATION).with_controller(port=controller.port, timeout_ms=TIMEOUT_MS)


def sets_received(controller):
    return [name for name, _ in controller.received if name in SET_COMMANDS]


def test_the_controller_station_opens_as_a_positioner_and_a_readout_in_offsets_from_the_origin(controller, tmp_path):
    x0, y0, z0 = controller.origin_m
    audit = tmp_path / "audit.log"
    with open_microscope(station_of(controller), audit_path=audit) as microscope:
        assert isinstance(microscope.positioner, Positioner) and isinstance(microscope.readout, JunctionReadout)
        assert not microscope.simulated and "Nanonis controller at 127.0.0.1" in microscope.description
        assert microscope.settings["controller"]["origin_m"] == list(controller.origin_m)
        assert controller.commands_received("FolMe.SpeedSet")[-1] == (pytest.approx(1e-7), 1)  # the lateral slew
        microscope.positioner.move_to((0.3, -0.3, 1.0))
        assert controller.offset_angstrom == pytest.approx((0.3, -0.3, 1.0), abs=1e-4)
        x, y, _ = controller.commands_received("FolMe.XYPosSet")[-1]
        assert (x, y) == (pytest.approx(x0 + 3e-11, abs=1e-20), pytest.approx(y0 - 3e-11, abs=1e-20))  # absolute, m
        assert microscope.positioner.read_back() == pytest.approx((0.3, -0.3, 1.0), abs=1e-4)
        assert 1e-10 < microscope.readout.read_current() < 1e-8
    assert controller.at_origin and controller.junction.bonded
    assert controller.commands_received("FolMe.SpeedSet")[-1] == (pytest.approx(2e-9), 0)  # the speed found, set back
    assert microscope.where_left == (f"the tip is left at the origin (X {x0:+.6g} m, Y {y0:+.6g} m, Z {z0:+.6g} m), "
                               "the Z controller is still off")
    commands = [c.split()[0] for _, i, c in read_audit(audit)]
    assert commands[:6] == ["ZCtrl.OnOffGet", "ZCtrl.StatusGet", "FolMe.XYPosGet", "ZCtrl.ZPosGet", "Bias.Get",
                            "FolMe.SpeedGet"]
    assert len(commands) == len(controller.received)  # every request is in the audit log
    assert "ZCtrl.OnOffSet" not in commands and "ZCtrl.Withdraw" not in commands
    assert controller.open_connections() == 0 or _eventually(lambda: controller.open_connections() == 0)


def _eventually(condition, seconds=1.0):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_every_z_move_asks_first_whether_the_z_controller_is_off(controller, tmp_path):
    with open_microscope(station_of(controller), audit_path=tmp_path / "audit.log") as microscope:
        before = len(controller.received)
        microscope.positioner.move_to((0.0, 0.0, 0.1))
        assert [name for name, _ in controller.received[before:]] == ["ZCtrl.OnOffGet", "ZCtrl.ZPosSet"]


@pytest.mark.parametrize("how", ["on", "hold"])
def test_a_z_controller_that_is_not_off_at_start_is_refused_and_nothing_is_set(controller, tmp_path, how):
    controller.switch_z_controller(True)
    if how == "hold":  # on in its module, off in the real-time controller: StatusGet says so
        controller._commands["ZCtrl.OnOffGet"] = ("", lambda a: (">I", (0,)))
        controller._commands["ZCtrl.StatusGet"] = ("", lambda a: (">H", (3,)))
    with pytest.raises(ZControllerOnError) as caught:
        open_microscope(station_of(controller), audit_path=tmp_path / "audit.log")
    message = str(caught.value)
    if how == "on":
        assert "the Z controller is on (ZCtrl.OnOffGet answered 1)" in message and "switch the Z controller off" in message
    else:
        assert "the Z controller module is on hold (ZCtrl.StatusGet answered 3)" in message
    assert "nothing was moved" in message
    assert sets_received(controller) == []
    assert _eventually(lambda: controller.open_connections() == 0)


def test_a_controller_that_is_not_there_is_one_clear_error(tmp_path):
    with VirtualNanonis() as gone:
        station = station_of(gone)
    with pytest.raises(InstrumentError, match=r"nanonis: cannot connect to 127\.0\.0\.1:\d+ .*TCP Programming Interface"):
        open_microscope(station, audit_path=tmp_path / "audit.log")


def test_an_error_status_is_an_instrument_fault_with_the_controllers_text_and_the_tip_returns(controller, tmp_path):
    with pytest.raises(ControllerError) as caught:
        with open_microscope(station_of(controller), audit_path=tmp_path / "audit.log") as microscope:
            microscope.positioner.move_to((0.0, 0.0, 0.5))
            controller.inject("error", command="ZCtrl.ZPosSet", message="Z out of range (test)")
            microscope.positioner.move_to((0.0, 0.0, 0.6))
    assert "the controller refused ZCtrl.ZPosSet Z=" in str(caught.value)
    assert "error 1, 'Z out of range (test)'" in str(caught.value)
    assert controller.at_origin
    assert caught.value.where_left.startswith("the tip is left at the origin") and caught.value.where_left.endswith("still off")


@pytest.mark.parametrize("kind, message", [
    ("drop", r"nanonis: lost the connection at ZCtrl\.(OnOffGet|ZPosSet)"),
    ("timeout", r"nanonis: no reply to ZCtrl\.(OnOffGet|ZPosSet) within 300 ms"),
])
def test_a_dropped_connection_or_a_reply_that_never_comes_ends_at_the_origin_on_a_new_connection(
        controller, tmp_path, kind, message):
    with pytest.raises(InstrumentError, match=message) as caught:
        with open_microscope(station_of(controller), audit_path=tmp_path / "audit.log") as microscope:
            microscope.positioner.move_to((0.3, 0.0, 1.0))
            controller.inject(kind, command="ZCtrl.ZPosSet" if kind == "timeout" else None)
            microscope.positioner.move_to((0.3, 0.0, 1.1))
    assert not isinstance(caught.value, LeftBehindError)
    assert controller.at_origin
    assert caught.value.where_left.startswith("the tip is left at the origin")


def test_the_z_controller_switched_on_behind_its_back_stops_z_returns_x_and_y_and_names_what_is_left(controller, tmp_path):
    with pytest.raises(LeftBehindError) as caught:
        with open_microscope(station_of(controller), audit_path=tmp_path / "audit.log") as microscope:
            microscope.positioner.move_to((0.3, 0.3, 1.0))
            z_writes = len(controller.commands_received("ZCtrl.ZPosSet"))
            controller.inject("z_on")
            microscope.positioner.move_to((0.3, 0.3, 1.1))
    message = str(caught.value)
    assert "the Z controller was switched on during the run (ZCtrl.OnOffGet answered 1), not by nanofab" in message
    assert "left behind: Z at +1e-10 m" in message and "X at" not in message and "Y at" not in message
    assert len(controller.commands_received("ZCtrl.ZPosSet")) == z_writes  # Z never written once it was on
    assert controller.z_controller_on  # and the feedback is left as the operator set it
    x, y, _ = controller.offset_angstrom
    assert (x, y) == (0.0, 0.0)
    assert caught.value.where_left.endswith("the Z controller is on: it was switched on during the run, not by nanofab")
    assert "z +0.700 Å from the origin" in caught.value.where_left  # 1.0 Å, less the feedback's 0.3 Å


def test_a_hung_controller_is_named_as_left_behind_within_bounded_time(controller, tmp_path):
    start = time.monotonic()
    with pytest.raises(LeftBehindError) as caught:
        with open_microscope(station_of(controller), audit_path=tmp_path / "audit.log") as microscope:
            microscope.positioner.move_to((0.0, 0.0, 0.3))
            controller.inject("timeout", count=None)
            microscope.positioner.move_to((0.0, 0.0, 0.4))
    assert "left behind: Z at" in str(caught.value)
    assert "could not be read" in caught.value.where_left
    assert time.monotonic() - start < 10 * TIMEOUT_MS / 1000 + 2


def test_a_dry_run_connects_to_nothing_and_audits_what_it_would_send(controller, tmp_path):
    audit = tmp_path / "audit.log"
    with open_microscope(station_of(controller), audit_path=audit, dry_run=True, sleep=lambda s: None) as microscope:
        assert microscope.description.startswith("dry run of station")
        microscope.positioner.move_to((0.3, 0.0, 0.5))
        assert microscope.readout.read_current() == pytest.approx(1e-9)
    assert controller.received == [] and controller.open_connections() == 0
    rows = read_audit(audit)
    assert rows and all(instrument == "nanonis (dry run)" for _, instrument, _ in rows)
    assert any(command.startswith("ZCtrl.ZPosSet Z=+5") for _, _, command in rows)


def test_the_controller_driver_is_registered_apart_from_the_instruments():
    nanonis = registry.controller("nanonis")
    assert nanonis.unit.symbol == "m" and nanonis.channels == ("X", "Y", "Z")
    assert "nanonis" not in registry.names() and registry.source("nanonis") is None
    assert nanonis.required() == ["host"]
