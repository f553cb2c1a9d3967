import sys

import numpy as np
import pytest
from PIL import Image

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.viz import plot_topdown, topdown_image


def floor_and_wall():
    """A 2 m x 1 m grey floor and a red wall along y = 1."""
    g = np.arange(0.01, 2.0, 0.02)  # cell centres, clear of raster edges
    fx, fy = np.meshgrid(g, np.arange(0.01, 1.0, 0.02))
    floor = np.c_[fx.ravel(), fy.ravel(), np.zeros(fx.size)]
    wx, wz = np.meshgrid(g, np.arange(0.0, 1.0, 0.02))
    wall = np.c_[wx.ravel(), np.full(wx.size, 1.0), wz.ravel()]
    rgb = np.r_[np.full((len(floor), 3), 100), np.tile([[200, 0, 0]], (len(wall), 1))].astype(np.uint8)
    return ColorPointMap.from_rgb(np.r_[floor, wall], rgb)


def test_topdown_image_dims_the_floor_and_keeps_walls():
    image, extent = topdown_image(floor_and_wall(), resolution=0.02)
    assert extent[0] == pytest.approx(0.0) and extent[3] >= 1.0
    assert image.shape[1] == 100
    # y = 1 (the top rows): the wall, seen from above at its highest point, in its own colour
    red = (image[:2, :, 0] > 150) & (image[:2, :, 1] < 50)
    assert red.any(axis=0).all()
    floor = image[-1]
    assert (floor > 150).all()  # grey 100 blended towards white


def test_plot_topdown_writes_a_png(tmp_path):
    path = plot_topdown(
        floor_and_wall(),
        {"route": np.array([[0.1, 0.1], [1.9, 0.8]])},
        tmp_path / "top.png",
        rooms=[("room", (1.0, 0.5))],
    )
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size[0] > 500


def test_missing_matplotlib_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ConfigError, match=r"rgbd-mcl\[viz\]"):
        plot_topdown(floor_and_wall(), {}, tmp_path / "x.png")
