import pytest

from rgbd_mcl.sim import RGBDCamera, build_apartment


@pytest.fixture(scope="session")
def apartment():
    return build_apartment(0)


@pytest.fixture(scope="session")
def camera(apartment):
    return RGBDCamera(apartment)
