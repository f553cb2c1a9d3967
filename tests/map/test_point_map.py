import numpy as np
import pytest

from rgbd_mcl.errors import MapFormatError
from rgbd_mcl.map.point_map import ColorPointMap


def test_validation_names_the_field():
    with pytest.raises(MapFormatError, match="xyz"):
        ColorPointMap(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(MapFormatError, match="hsv"):
        ColorPointMap(np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(MapFormatError, match="NaN"):
        ColorPointMap(np.full((1, 3), np.nan), np.zeros((1, 3)))


def test_voxel_downsample_averages_per_voxel():
    xyz = np.array([[0.001, 0.001, 0.001], [0.009, 0.009, 0.009], [0.05, 0.0, 0.0]])
    rgb = np.array([[255, 0, 0], [255, 0, 0], [0, 0, 255]], np.uint8)
    m = ColorPointMap.from_rgb(xyz, rgb).voxel_downsample(0.02)
    assert len(m) == 2
    order = np.argsort(m.xyz[:, 0])
    np.testing.assert_allclose(m.xyz[order[0]], [0.005, 0.005, 0.005], atol=1e-6)
    np.testing.assert_array_equal(m.rgb[order], [[255, 0, 0], [0, 0, 255]])
