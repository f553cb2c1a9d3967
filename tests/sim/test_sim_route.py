import numpy as np
import pytest

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import wrap_angle
from rgbd_mcl.sim import drive, localization_route, mapping_route, quick_route
from rgbd_mcl.sim.route import RATE_HZ, SPEED, TURN_RATE


def rooms_visited(scene, route):
    seq = []
    for name in scene.room_at(route.poses[:, :2]):
        if not seq or seq[-1] != name:
            seq.append(name)
    return seq


def test_localization_route_is_20_m_hallway_dining_bedroom(apartment):
    route = localization_route(apartment)
    assert route.length == pytest.approx(20.0, abs=1.0)
    assert rooms_visited(apartment, route) == ["hallway", "dining_room", "bedroom"]


@pytest.mark.parametrize("make", [localization_route, mapping_route, quick_route])
def test_routes_are_drivable_differential_drive_paths(apartment, make):
    route = make(apartment)
    assert route.poses.shape == (len(route), 3) and route.timestamps.shape == (len(route),)
    np.testing.assert_allclose(np.diff(route.timestamps), 1.0 / RATE_HZ)
    step = np.hypot(*np.diff(route.poses[:, :2], axis=0).T)
    turn = np.abs(wrap_angle(np.diff(route.poses[:, 2])))
    assert step.max() <= SPEED / RATE_HZ + 1e-9 and turn.max() <= TURN_RATE / RATE_HZ + 1e-9
    # a differential drive moves along its heading (or turns in place)
    moving = step > 1e-9
    heading = np.arctan2(*np.diff(route.poses[:, :2], axis=0)[moving][:, ::-1].T)
    np.testing.assert_allclose(wrap_angle(heading - route.poses[1:, 2][moving]), 0.0, atol=1e-9)
    # a Kobuki-sized base (radius 0.18 m) never touches walls or furniture
    assert apartment.is_free(route.poses[:, :2], clearance=0.2).all()


def test_mapping_route_tours_every_room_turning_in_place(apartment):
    route = mapping_route(apartment)
    assert set(rooms_visited(apartment, route)) == {r.name for r in apartment.rooms}
    assert route.rotation > 10 * 2 * np.pi
    keys = route.keyframes(0.25, np.radians(20))
    assert 200 < len(keys) < 600 and keys[0] == 0


def test_quick_route_is_a_few_metres(apartment):
    assert 2.0 < quick_route(apartment).length < 6.0


def test_drive_turns_then_goes_straight():
    route = drive(
        "t", (0.0, 0.0, 0.0), [("goto", 0.0, 1.0), ("spin", np.pi)], rate_hz=10, speed=0.5, turn_rate=1.0
    )
    np.testing.assert_allclose(route.poses[-1], [0.0, 1.0, wrap_angle(1.5 * np.pi)], atol=1e-12)
    assert route.length == pytest.approx(1.0)
    assert route.rotation == pytest.approx(1.5 * np.pi)
    with pytest.raises(ConfigError):
        drive("bad", (0.0, 0.0, 0.0), [("jump", 1.0)])
