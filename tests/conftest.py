"""Fixtures shared across the test tree (builders themselves live in tests.builders)."""

import signal

import pytest

from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.sim import RGBDCamera, build_apartment
from rgbd_mcl.sim.scene import Scene
from tests.builders import build_room_map


@pytest.fixture(scope="module")
def room_map() -> ColorPointMap:
    """The ray-cast room's map, built from frames on a separate mapping path (turning on the spot)."""
    return build_room_map()


@pytest.fixture(scope="session")
def apartment() -> Scene:
    return build_apartment(0)


@pytest.fixture(scope="session")
def camera(apartment: Scene) -> RGBDCamera:
    return RGBDCamera(apartment)


@pytest.fixture
def ctrl_c():
    """SIGINT raising KeyboardInterrupt, as Python installs it at start, for tests that send it: a suite
    started in the background (``cmd &`` in a script) inherits SIGINT ignored."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)
