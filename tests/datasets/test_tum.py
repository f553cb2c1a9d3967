"""TUM RGB-D loader: layout, association, intrinsics formats, depth scale and error messages."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rgbd_mcl.camera import Intrinsics
from rgbd_mcl.datasets import Dataset, detect_kind, open_dataset
from rgbd_mcl.datasets.tum import DepthScaleWarning, TumRgbd, read_intrinsics
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.geometry import matrix_from_xyz_rpy
from rgbd_mcl.trajectory import Trajectory, write_tum

W, H = 8, 6
K_LINE = "20.0 21.0 3.5 2.5"


def depth_units(i: int) -> np.ndarray:
    """A 16-bit depth image whose pixels encode frame and position, with one invalid pixel."""
    d = (1000 + 100 * i + np.arange(W * H).reshape(H, W)).astype(np.uint16)
    d[0, 0] = 0
    return d


def rgb_pixels(i: int) -> np.ndarray:
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[..., 0] = 10 * i
    rgb[..., 1] = np.arange(W)[None, :] * 20
    rgb[..., 2] = 200
    return rgb


def make_tum(
    root: Path,
    n: int = 4,
    *,
    dt_depth: float = 0.004,
    depth_scale: float = 5000.0,
    associations: bool = False,
    intrinsics: str | None = K_LINE,
) -> Path:
    """A small TUM folder: n frames 30 ms apart, depth stamps ``dt_depth`` after colour, ground truth
    at 100 Hz covering all frames. Depth values are ``depth_units(i)`` (units of 1/depth_scale m)."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "rgb").mkdir(exist_ok=True)
    (root / "depth").mkdir(exist_ok=True)
    rgb_lines, depth_lines, assoc = ["# color images", "# timestamp filename"], ["# depth"], []
    for i in range(n):
        t = 10.0 + 0.03 * i
        Image.fromarray(rgb_pixels(i), "RGB").save(root / f"rgb/{i}.png")
        Image.fromarray(depth_units(i)).save(root / f"depth/{i}.png")
        rgb_lines.append(f"{t:.6f} rgb/{i}.png")
        depth_lines.append(f"{t + dt_depth:.6f} depth/{i}.png")
        assoc.append(f"{t:.6f} rgb/{i}.png {t + dt_depth:.6f} depth/{i}.png")
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    if associations:
        (root / "associations.txt").write_text("\n".join(assoc) + "\n")
    t_gt = 9.99 + 0.01 * np.arange(4 * n + 4)
    xyz = np.stack([t_gt - 10.0, np.zeros_like(t_gt), np.ones_like(t_gt)], axis=1)
    write_tum(root / "groundtruth.txt", Trajectory(t_gt, matrix_from_xyz_rpy(xyz, np.zeros_like(xyz))))
    if intrinsics is not None:
        (root / "intrinsics.txt").write_text(intrinsics + "\n")
    return root


def test_loads_frames_in_metres_with_associations_by_nearest_timestamp(tmp_path: Path) -> None:
    ds = TumRgbd(make_tum(tmp_path / "seq"))
    assert isinstance(ds, Dataset)
    assert len(ds) == 4 and ds.name == "seq"
    np.testing.assert_allclose(ds.timestamps(), 10.0 + 0.03 * np.arange(4))
    assert ds.intrinsics == Intrinsics(20.0, 21.0, 3.5, 2.5, W, H)
    np.testing.assert_array_equal(ds.T_base_camera, np.eye(4))
    frames = list(ds.frames())
    assert [f.timestamp for f in frames] == list(ds.timestamps())
    for i, f in enumerate(frames):
        assert f.depth.dtype == np.float32 and f.depth.shape == (H, W)
        np.testing.assert_allclose(f.depth, depth_units(i) / 5000.0, rtol=1e-6)
        assert f.depth[0, 0] == 0.0
        np.testing.assert_array_equal(f.rgb, rgb_pixels(i))
    assert ds.odometry() is None


def test_millimetre_depth_scale(tmp_path: Path) -> None:
    ds = TumRgbd(make_tum(tmp_path / "seq"), depth_scale=1000.0)
    np.testing.assert_allclose(ds.frame(2).depth, depth_units(2) / 1000.0, rtol=1e-6)


def test_associations_file_is_used_when_present(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq", associations=True, dt_depth=0.5)  # too far apart for max_dt
    ds = TumRgbd(root)
    assert len(ds) == 4
    assert ds.depth_paths[1].name == "1.png"


def test_nearest_timestamp_association_drops_unmatched_frames(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    lines = (root / "depth.txt").read_text().splitlines()
    (root / "depth.txt").write_text("\n".join(lines[:-1]) + "\n")  # the last colour image has no depth
    ds = TumRgbd(root)
    assert len(ds) == 3
    with pytest.raises(DatasetError, match="max_dt"):
        TumRgbd(make_tum(tmp_path / "far", dt_depth=1.0))


def test_association_with_a_shifted_first_line_and_unequal_lists(tmp_path: Path) -> None:
    """Colour frame 0 has no depth and depth.txt ends with an extra reading: colour i pairs with depth line
    i - 1, so each frame must take its depth from the depth match, not from the colour index."""
    root = make_tum(tmp_path / "seq", n=5)
    lines = (root / "depth.txt").read_text().splitlines()
    extra = "11.000000 depth/0.png"  # far from every colour stamp
    (root / "depth.txt").write_text("\n".join([lines[0], *lines[2:], extra]) + "\n")
    ds = TumRgbd(root)
    assert len(ds) == 4
    np.testing.assert_allclose(ds.timestamps(), 10.0 + 0.03 * np.arange(1, 5))
    assert [p.name for p in ds.depth_paths] == ["1.png", "2.png", "3.png", "4.png"]
    for k, frame in enumerate(ds.frames()):
        np.testing.assert_allclose(frame.depth, depth_units(k + 1) / 5000.0, rtol=1e-6)
        np.testing.assert_array_equal(frame.rgb, rgb_pixels(k + 1))


def test_groundtruth_is_matched_to_frames_and_follows_the_mount(tmp_path: Path) -> None:
    T_bc = matrix_from_xyz_rpy(np.array([0.1, 0.0, 0.5]), np.array([0.0, 0.2, 0.0]))
    ds = TumRgbd(make_tum(tmp_path / "seq"), T_base_camera=T_bc)
    gt = ds.groundtruth()
    assert gt is not None and gt.shape == (4, 4, 4)
    T_world_camera = gt @ T_bc
    np.testing.assert_allclose(T_world_camera[:, 0, 3], 0.03 * np.arange(4), atol=1e-9)
    np.testing.assert_allclose(T_world_camera[:, 2, 3], 1.0, atol=1e-9)


def test_frames_without_groundtruth_get_nan_rows_and_missing_file_gives_none(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    lines = (root / "groundtruth.txt").read_text().splitlines()
    (root / "groundtruth.txt").write_text("\n".join(lines[:6]) + "\n")  # 9.99-10.03 s: frames 0 and 1
    gt = TumRgbd(root).groundtruth()
    assert gt is not None
    assert np.isfinite(gt[:2]).all() and np.isnan(gt[2:]).all()
    (root / "groundtruth.txt").unlink()
    assert TumRgbd(root).groundtruth() is None
    assert TumRgbd(make_tum(tmp_path / "b"), groundtruth=False).groundtruth() is None


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            " 2.0e+01\t  0.0\t  3.5\t\n 0.0\t 2.1e+01\t 2.5\t\n 0\t 0\t 1\t\n",
            Intrinsics(20.0, 21.0, 3.5, 2.5, W, H),
        ),
        ("# fx fy cx cy width height\n20 21 3.5 2.5 8 6\n", Intrinsics(20.0, 21.0, 3.5, 2.5, 8, 6)),
        ("20, 21, 3.5, 2.5\n", Intrinsics(20.0, 21.0, 3.5, 2.5, W, H)),
    ],
)
def test_intrinsics_file_formats(tmp_path: Path, text: str, expected: Intrinsics) -> None:
    path = tmp_path / "k.txt"
    path.write_text(text)
    assert read_intrinsics(path, W, H) == expected


def test_sun3d_intrinsics_file_layout_reads(tmp_path: Path) -> None:
    # the exact layout of camera-intrinsics.txt in the SUN3D / 3DMatch data: tab-separated 3x3
    path = tmp_path / "camera-intrinsics.txt"
    path.write_text(
        " 5.70342205e+02\t  0.00000000e+00\t  3.20000000e+02\t\n"
        " 0.00000000e+00\t  5.70342205e+02\t  2.40000000e+02\t\n"
        " 0.00000000e+00\t  0.00000000e+00\t  1.00000000e+00\t\n"
    )
    assert read_intrinsics(path, 640, 480) == Intrinsics(570.342205, 570.342205, 320.0, 240.0, 640, 480)


def test_intrinsics_from_parent_folder_preset_or_value(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq", intrinsics=None)
    (tmp_path / "camera-intrinsics.txt").write_text("20 0 3.5\n0 21 2.5\n0 0 1\n")
    assert TumRgbd(root).intrinsics.fx == 20.0
    with pytest.raises(DatasetError, match="expect 640x480"):
        TumRgbd(root, intrinsics="tum-fr1")
    given = Intrinsics(30.0, 30.0, 4.0, 3.0, W, H)
    assert TumRgbd(root, intrinsics=given).intrinsics == given


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("1 2 3\n4 5 6\n", "unrecognised intrinsics layout"),
        ("20 21 x 2.5\n", r"k\.txt:1: non-numeric"),
        ("20 0 3.5\n0 21 2.5\n0.5 0 1\n", "pinhole matrix"),
        ("-20 21 3.5 2.5\n", "positive focal lengths"),
        ("20 21 300 2.5\n", "principal point"),
    ],
)
def test_garbled_intrinsics_are_clear_errors(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "k.txt"
    path.write_text(text)
    with pytest.raises(DatasetError, match=match):
        read_intrinsics(path, W, H)


def test_image_size_not_matching_intrinsics(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq", intrinsics="20 21 3.5 2.5 10 6")
    with pytest.raises(DatasetError, match=r"0\.png: image is 8x6 but the intrinsics expect 10x6"):
        TumRgbd(root)
    root = make_tum(tmp_path / "seq2")
    Image.fromarray(np.zeros((H, W + 2, 3), np.uint8), "RGB").save(root / "rgb/2.png")
    ds = TumRgbd(root)
    with pytest.raises(DatasetError, match=r"rgb/2\.png: image is 10x6"):
        list(ds.frames())


def test_missing_index_file_names_it(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    (root / "depth.txt").unlink()
    with pytest.raises(DatasetError, match=r"depth\.txt: no such index file"):
        TumRgbd(root)
    with pytest.raises(DatasetError, match="no such TUM sequence folder"):
        TumRgbd(tmp_path / "nowhere")


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ("10.5", r"rgb\.txt:5: 1 columns; expected 2"),
        ("ten rgb/0.png", r"rgb\.txt:5: timestamp 'ten' is not a number"),
        ("10.01 rgb/0.png", r"rgb\.txt:5: timestamp 10.01 is not after the previous"),
    ],
)
def test_garbled_or_out_of_order_index_lines_name_file_and_line(
    tmp_path: Path, line: str, match: str
) -> None:
    root = make_tum(tmp_path / "seq", n=2)
    with (root / "rgb.txt").open("a") as f:
        f.write(line + "\n")
    with pytest.raises(DatasetError, match=match):
        TumRgbd(root)


def test_frames_are_read_lazily_and_truncated_png_is_named(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    data = (root / "depth/3.png").read_bytes()
    (root / "depth/3.png").write_bytes(data[: len(data) // 2])
    ds = TumRgbd(root)  # opening reads no pixels
    frames = ds.frames()
    assert next(frames).timestamp == 10.0
    with pytest.raises(DatasetError, match=r"depth/3\.png: cannot decode image"):
        list(frames)


def test_missing_image_and_eight_bit_depth_are_errors(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    (root / "rgb/1.png").unlink()
    with pytest.raises(DatasetError, match=r"rgb/1\.png: no such image file"):
        TumRgbd(root).frame(1)
    Image.fromarray(np.full((H, W), 7, np.uint8), "L").save(root / "depth/2.png")
    with pytest.raises(DatasetError, match="expected a 16-bit single-channel PNG"):
        TumRgbd(root).frame(2)


def test_implausible_depth_scale_warns_once(tmp_path: Path) -> None:
    ds = TumRgbd(make_tum(tmp_path / "seq"), depth_scale=1.0)  # 1000+ units read as metres
    with pytest.warns(DepthScaleWarning, match="median depth"):
        ds.frame(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds.frame(1)  # checked on the first frame only
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        TumRgbd(make_tum(tmp_path / "ok"), depth_scale=1000.0).frame(0)


def test_open_dataset_detects_and_checks_kinds(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    assert detect_kind(root) == "tum"
    ds = open_dataset(root, depth_scale=1000.0)
    assert isinstance(ds, TumRgbd) and ds.depth_scale == 1000.0
    bag = tmp_path / "x.bag"
    bag.write_bytes(b"")
    assert detect_kind(bag) == "rosbag"
    (tmp_path / "ros2").mkdir()
    (tmp_path / "ros2" / "metadata.yaml").write_text("")
    assert detect_kind(tmp_path / "ros2") == "rosbag"
    with pytest.raises(DatasetError, match="unrecognised dataset"):
        detect_kind(tmp_path)
    with pytest.raises(DatasetError, match="no such dataset"):
        open_dataset(tmp_path / "missing")
    with pytest.raises(ConfigError, match="expected one of tum, rosbag, sim"):
        open_dataset(root, kind="kitti")
    with pytest.raises(ConfigError, match="unknown option"):
        open_dataset(root, depth_topic="/x")
