import numpy as np
import pytest

from rgbd_mcl.map import build_index
from rgbd_mcl.sim.world import prepare_world
from rgbd_mcl.studies.twin_rooms import twin_contrast, twin_filter_trial


@pytest.fixture(scope="module")
def world_and_index():
    world = prepare_world(seed=0)
    return world, build_index("grid", world.point_map, 0.08)


def test_colour_tells_the_twin_rooms_apart_where_geometry_does_not(world_and_index):
    world, index = world_and_index
    contrast = twin_contrast(world, index, points=200)
    assert len(contrast.frames) > 50
    # Geometry alone is ambiguous (under 5 nats) or wrong in a share of the frames; colour in none.
    assert np.mean(contrast.geometry_margin < 5) > 0.05
    assert np.mean(contrast.geometry_margin <= 0) > 0.0
    assert np.min(contrast.color_margin) > 5
    assert np.median(contrast.color_margin) > 3 * np.median(contrast.geometry_margin)


def test_a_bimodal_filter_settles_in_the_right_room_with_colour(world_and_index):
    world, index = world_and_index
    frame = int(twin_contrast(world, index, points=100).frames[0])
    assert twin_filter_trial(world, index, use_color=True, frame=frame, iterations=8, particles=100) > 0.9
