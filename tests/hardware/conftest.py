"""Tests against real instruments: skipped unless `--visa-address` is given (the option is in tests/conftest.py).

    pytest tests/hardware --visa-address keysight_dmm=TCPIP::192.168.10.23::5025::SOCKET
    pytest tests/hardware --visa-address TCPIP::192.168.10.21::5025::SOCKET      # identity only

These tests only ask: they never write a voltage, so they are safe with a tip in contact.
"""

import pytest

DRIVERS = ("keysight_b2900", "keysight_dmm")


def _parse(value):
    driver, sep, address = value.partition("=")
    if not sep:
        return None, value
    if driver not in DRIVERS:
        raise pytest.UsageError(f"--visa-address {value}: unknown driver {driver!r} (one of {', '.join(DRIVERS)})")
    return driver, address


@pytest.fixture(scope="session")
def instruments(request):
    """(driver or None, address) for each --visa-address; skips the test when there is none."""
    values = request.config.getoption("--visa-address")
    if not values:
        pytest.skip("no --visa-address given: hardware tests skipped")
    return [_parse(v) for v in values]


@pytest.fixture(scope="session")
def manager():
    from drivers.transport import resource_manager

    return resource_manager("@py")
