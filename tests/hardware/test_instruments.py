"""Read-only checks of real instruments (see conftest.py): identity, error queue, a reading."""

import math

import pytest

from drivers.audit import AuditLog
from drivers.keysight_b2900 import OUTPUT_QUERY, VOLTS_QUERY, channels_of_model
from drivers.keysight_dmm import KeysightDmm
from drivers.transport import VisaTransport, check_errors, query_float


def connect(manager, address, name="hardware"):
    return VisaTransport(manager, name, address, AuditLog(None), timeout_ms=5000)


def test_every_instrument_answers_its_identity_and_has_an_empty_error_queue(instruments, manager):
    for _, address in instruments:
        transport = connect(manager, address)
        try:
            assert transport.query("*IDN?").strip()
            check_errors(transport)
        finally:
            transport.close()


def test_b2900_reports_its_channels_setpoints_without_changing_them(instruments, manager):
    sources = [address for driver, address in instruments if driver == "keysight_b2900"]
    if not sources:
        pytest.skip("no --visa-address keysight_b2900=...")
    for address in sources:
        transport = connect(manager, address, "b2900")
        try:
            count = channels_of_model(transport.query("*IDN?"))
            assert count in (1, 2)
            for n in range(1, count + 1):
                assert math.isfinite(query_float(transport, VOLTS_QUERY.format(n=n)))
                assert transport.query(OUTPUT_QUERY.format(n=n)).strip() in ("0", "1")
        finally:
            transport.close()


def test_dmm_configures_and_reads_a_finite_voltage(instruments, manager):
    dmms = [address for driver, address in instruments if driver == "keysight_dmm"]
    if not dmms:
        pytest.skip("no --visa-address keysight_dmm=...")
    for address in dmms:
        transport = connect(manager, address, "dmm")
        try:
            dmm = KeysightDmm(transport, nplc=1.0, range_volts=10.0, identity=transport.query("*IDN?"))
            dmm.configure()
            assert abs(dmm.read_volts()) < 12.0
        finally:
            transport.close()
