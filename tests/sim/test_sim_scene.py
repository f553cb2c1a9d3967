import numpy as np
import pytest

from rgbd_mcl.sim import build_apartment
from rgbd_mcl.sim.apartment import ROOMS


def test_same_seed_same_scene_other_seed_other_colours():
    a, b, c = build_apartment(3), build_apartment(3), build_apartment(4)
    for name in ("box_lo", "box_hi", "box_material", "cylinders", "cylinder_material", "room_floor_material"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.materials == b.materials and a.box_labels == b.box_labels
    assert a.materials != c.materials
    # the layout is the seed's to colour, not to move: walls and rooms stay put
    walls = [i for i, label in enumerate(a.box_labels) if label.endswith("/wall")]
    np.testing.assert_array_equal(a.box_lo[walls], c.box_lo[walls])
    assert a.rooms == c.rooms


def test_apartment_has_the_five_rooms_in_about_10_by_8_m(apartment):
    assert {r.name for r in apartment.rooms} == {
        "hallway",
        "dining_room",
        "bedroom",
        "kitchen",
        "living_room",
    }
    lo, hi = apartment.bounds
    np.testing.assert_allclose(hi[:2] - lo[:2], [10.1, 8.1], atol=0.01)
    assert hi[2] == pytest.approx(2.5)
    assert apartment.room_at([[1.0, 1.0], [4.0, 6.0], [20.0, 0.0]]) == ["hallway", "bedroom", None]


def _raster(scene, room, z_range, res=0.01):
    """Occupancy (cells of res metres, centres offset by half a cell) of footprints inside the room cell."""
    (x0, y0), (x1, y1) = room.lo, room.hi
    xs = x0 + (np.arange(round((x1 - x0) / res)) + 0.5) * res
    ys = y0 + (np.arange(round((y1 - y0) / res)) + 0.5) * res
    occ = np.zeros((len(ys), len(xs)), bool)
    for rx0, ry0, rx1, ry1 in scene.footprints(z_range):
        occ[np.ix_((ys >= ry0) & (ys < ry1), (xs >= rx0) & (xs < rx1))] = True
    return occ


@pytest.mark.parametrize("z_range", [(0.0, np.inf), (0.15, 0.35)], ids=["full-height", "laser-height"])
def test_symmetric_rooms_share_their_2d_footprint(apartment, z_range):
    pair = apartment.symmetric_rooms
    first, second = apartment.room(pair.first), apartment.room(pair.second)
    # the transform maps the first room's cell onto the second's
    corners = np.array([first.lo, first.hi]) @ pair.T_second_first[:2, :2].T + pair.T_second_first[:2, 3]
    np.testing.assert_allclose(corners, [second.lo, second.hi])
    a, b = _raster(apartment, first, z_range), _raster(apartment, second, z_range)
    assert a.mean() > 0.1  # walls and furniture are there at all
    np.testing.assert_array_equal(a, b)


def _room_boxes(scene, name):
    idx = [i for i, label in enumerate(scene.box_labels) if label.startswith(name + "/")]
    return idx


def test_symmetric_rooms_differ_in_3d_and_colour(apartment):
    pair = apartment.symmetric_rooms
    a, b = _room_boxes(apartment, pair.first), _room_boxes(apartment, pair.second)
    shift = pair.T_second_first[:3, 3]
    shapes_a = {
        tuple(np.round(np.r_[apartment.box_lo[i] + shift, apartment.box_hi[i] + shift], 6)) for i in a
    }
    shapes_b = {tuple(np.round(np.r_[apartment.box_lo[i], apartment.box_hi[i]], 6)) for i in b}
    tops_a = {s[5] for s in shapes_a if s[5] < 2.5}
    tops_b = {s[5] for s in shapes_b if s[5] < 2.5}
    assert shapes_a != shapes_b and tops_a != tops_b
    mats_a = {apartment.box_material[i] for i in a}
    mats_b = {apartment.box_material[i] for i in b}
    assert not mats_a & mats_b
    wall = lambda idx: np.array(apartment.materials[apartment.box_material[idx[0]]].color_a)
    assert np.abs(wall(a) - wall(b)).sum() > 0.3


def test_twin_pose_maps_poses_between_the_rooms(apartment):
    pair = apartment.symmetric_rooms
    pose = np.array([2.6, 6.9, 0.3])
    twin = pair.twin_pose(pose)
    assert apartment.room_at(twin[:2]) == [pair.second]
    np.testing.assert_allclose(twin, [7.6, 6.9, 0.3])


def test_free_space_is_the_floor_minus_furniture(apartment):
    free = apartment.free_space(resolution=0.05, robot_radius=0.2)
    total = sum((r.hi[0] - r.lo[0]) * (r.hi[1] - r.lo[1]) for r in ROOMS)
    assert 0.35 * total < free.area < 0.75 * total
    assert free.contains(np.array([[2.6, 6.9], [1.5, 3.05]])).all()
    # on the bed, in a wall, outside
    assert not apartment.is_free(np.array([[1.0, 7.0], [3.0, 1.0], [11.0, 1.0]]), 0.2).any()


def test_distance_to_surface(apartment):
    d = apartment.distance_to_surface(np.array([[1.5, 2.0, 0.0], [1.5, 2.0, 1.0], [2.95, 1.0, 1.0]]))
    assert d[0] == pytest.approx(0.0) and d[2] == pytest.approx(0.0, abs=1e-9)
    assert d[1] > 0.5
