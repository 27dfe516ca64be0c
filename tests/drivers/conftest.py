"""Fixtures for the driver tests."""

import pytest

from drivers.virtual_lab import VirtualLab
from labtools import fast_station


@pytest.fixture
def lab():
    """A running virtual lab on free ports of 127.0.0.1, closed after the test."""
    with VirtualLab(fast_station()).start() as running:
        yield running


@pytest.fixture
def metre_stage():
    """The test driver of a stage in metres (tests/drivers/metre_stage.py), registered for one test."""
    import metre_stage as module
    from drivers import registry

    registry.register(module.DRIVER)
    try:
        yield module
    finally:
        registry.unregister(module.DRIVER.name)


@pytest.fixture
def decade_amplifier():
    """The test driver of an amplifier switched in decades (tests/drivers/decade_amplifier.py), registered for one test."""
    import decade_amplifier as module
    from drivers import registry

    registry.register(module.DRIVER)
    try:
        yield module
    finally:
        registry.unregister(module.DRIVER.name)
