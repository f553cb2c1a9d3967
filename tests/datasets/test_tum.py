"""TUM RGB-D loader: layout, association, intrinsics formats, depth scale and error messages."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rgbd_mcl.camera import Intrinsics, check_intrinsics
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
    with pytest.warns(UserWarning, match="seq: 3 frames: 1 of 4 colour images \\(rgb.txt\\) and 0 of 3 depth images "
                                         "\\(depth.txt\\) have no partner within max_dt=0.02 s and are left out"):
        ds = TumRgbd(root)  # 200,000 colour lines gave 16 frames without a word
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
    with pytest.warns(UserWarning, match="4 frames: 1 of 5 colour images .* and 1 of 5 depth images"):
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
    Image.fromarray(np.ones((H, W + 2), np.uint16)).save(root / "depth/1.png")  # a later depth image
    with pytest.raises(DatasetError, match=r"depth/1\.png: image is 10x6"):
        ds.frame(1)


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
    with pytest.warns(DepthScaleWarning, match=r"^\S+/seq/depth/0\.png: median depth"):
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


# -- every refusal, word for word; every bound where the message puts it ----------------------------------


def message(call, *args, **kwargs) -> str:
    with pytest.raises(DatasetError) as info:
        call(*args, **kwargs)
    return str(info.value)


@pytest.mark.parametrize(
    ("columns", "text", "expected"),
    [
        (2, "1.0 a.png b", "3 columns; expected 2 (timestamp path)"),
        (4, "1.0 a.png 1.0", "3 columns; expected 4 (t_rgb rgb_path t_depth depth_path)"),
        (2, "inf a.png", "timestamp 'inf' is not finite"),
        (4, "1.0 a.png nan b.png", "timestamp 'nan' is not finite"),
        (2, "2.0 a.png\n2.0 b.png", "timestamp 2.0 is not after the previous 2.0; expected timestamps in increasing order"),
    ],
)
def test_index_file_errors_name_file_line_and_layout(tmp_path: Path, columns: int, text: str, expected: str) -> None:
    from rgbd_mcl.datasets.tum import read_index

    path = tmp_path / "index.txt"
    path.write_text("# header\n" + text + "\n")
    number = 2 + text.count("\n")
    assert message(read_index, path, columns) == f"{path}:{number}: {expected}"


def test_index_file_without_frames_and_missing_intrinsics_file(tmp_path: Path) -> None:
    from rgbd_mcl.datasets.tum import read_index

    (tmp_path / "empty.txt").write_text("# nothing\n\n")
    assert message(read_index, tmp_path / "empty.txt") == f"{tmp_path / 'empty.txt'}: index file lists no frames"
    assert message(read_intrinsics, tmp_path / "none.txt") == f"{tmp_path / 'none.txt'}: no such intrinsics file"


@pytest.mark.parametrize(
    ("text", "size", "expected"),
    [
        ("20 0 3\n0 21 2\n0 0 1", (8, 6), None),
        ("20 0 3\n1 21 2\n0 0 1", (8, 6), ("expected a pinhole matrix [[fx 0 cx] [0 fy cy] [0 0 1]], got "
                                          "[[20.0, 0.0, 3.0], [1.0, 21.0, 2.0], [0.0, 0.0, 1.0]]")),
        ("20 1 3\n0 21 2\n0 0 1", (8, 6), "expected a pinhole matrix"),
        ("20 21 3 2 8.5 6", (None, None), "image size 8.5 is not a positive whole number of pixels"),
        ("20 21 3 2 8 0", (None, None), "image size 0.0 is not a positive whole number of pixels"),
        ("20 21 3 2 8 -6", (None, None), "image size -6.0 is not a positive whole number of pixels"),
        ("20 21 3 2", (None, 6), "the file gives no image size; pass width and height"),
        ("20 21 3 2", (8, None), "the file gives no image size; pass width and height"),
        ("20 21 3 2 8\n20 21 3 2 8 6", (8, 6), ("unrecognised intrinsics layout (rows of [5, 6] numbers); expected "
                                               "a 3x3 matrix or one line 'fx fy cx cy [width height]'")),
        ("20 21 3 2\n1 2 3 4", (8, 6), "unrecognised intrinsics layout (rows of [4, 4] numbers)"),
        ("0 21 3 2", (8, 6), "expected finite, positive focal lengths, got fx=0.0 fy=21.0"),
        ("20 0 3 2", (8, 6), "expected finite, positive focal lengths, got fx=20.0 fy=0.0"),
        ("20 21 8.5 2", (8, 6), "principal point (8.5, 2.0) lies outside the 8x6 image"),
        ("20 21 3 -0.5", (8, 6), "principal point (3.0, -0.5) lies outside the 8x6 image"),
        ("20 21 -0.5 3", (8, 6), "principal point (-0.5, 3.0) lies outside the 8x6 image"),
        ("20 21 3 6.5", (8, 6), "principal point (3.0, 6.5) lies outside the 8x6 image"),
    ],
)
def test_intrinsics_refusals_word_for_word(tmp_path: Path, text: str, size, expected: str | None) -> None:
    path = tmp_path / "K.txt"
    path.write_text(text + "\n")
    if expected is None:
        assert read_intrinsics(path, *size) == Intrinsics(20.0, 21.0, 3.0, 2.0, 8, 6)
        return
    got = message(read_intrinsics, path, *size)
    assert got.startswith(f"{path}: {expected}"), got


@pytest.mark.parametrize(
    "k",
    [Intrinsics(0.5, 0.5, 0.0, 0.0, 1, 1), Intrinsics(20.0, 21.0, 8.0, 6.0, 8, 6), Intrinsics(0.35, 343.0, 4, 3, 8, 6)],
)
def test_intrinsics_on_the_bounds_are_accepted(k: Intrinsics) -> None:
    """The last: fields of view of 169.99 and 1.002 deg, the FIELD_OF_VIEW_DEG bounds."""
    assert check_intrinsics(k, "K") is k


@pytest.mark.parametrize(
    ("k", "expected"),
    [(Intrinsics(20.0, 21.0, 3.0, 2.0, 0, 6), "K: expected a positive image size, got 0x6"),
     (Intrinsics(20.0, 21.0, 3.0, 2.0, 8, 0), "K: expected a positive image size, got 8x0"),
     (Intrinsics(float("nan"), 21.0, 3.0, 2.0, 8, 6), "K: expected finite, positive focal lengths, got fx=nan fy=21.0"),
     # 1e-300 px put every point at infinity (calibrate's internal error), 1e300 px ran to metres of error
     (Intrinsics(1e-300, 570.0, 320, 240, 640, 480), ("K: fx 1e-300 px gives a 180 deg field of view across 640 px; "
                                                     "expected a depth camera's, 1 to 170 deg (fx 28 to 36668 px)")),
     (Intrinsics(570.0, 1e300, 320, 240, 640, 480), ("K: fy 1e+300 px gives a 2.75e-296 deg field of view across "
                                                    "480 px; expected a depth camera's, 1 to 170 deg (fy 21 to 27501 px)"))],
)
def test_intrinsics_size_finite_and_field_of_view_checks(k: Intrinsics, expected: str) -> None:
    assert message(check_intrinsics, k, "K") == expected


def test_a_one_pixel_image_size_from_the_file(tmp_path: Path) -> None:
    (tmp_path / "K.txt").write_text("2 2 0.5 0.5 1 1\n")
    assert read_intrinsics(tmp_path / "K.txt") == Intrinsics(2.0, 2.0, 0.5, 0.5, 1, 1)


def test_image_limits_are_checked_from_the_header(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An 8x6 depth image decodes into 8 * 6 * 1 * 4 bytes: exactly the budget passes, a byte less does
    not; likewise 48 pixels against the pixel limit."""
    from rgbd_mcl.datasets import tum

    path = make_tum(tmp_path / "seq") / "depth" / "0.png"
    monkeypatch.setattr(tum, "memory_budget", lambda: 192)
    assert tum.read_depth_png(path, 5000.0).shape == (H, W)
    monkeypatch.setattr(tum, "memory_budget", lambda: 191)
    assert message(tum.read_depth_png, path, 5000.0) == (
        f"{path}: image is 8x6, 192 bytes once decoded; more than the memory budget of 191 bytes (--memory-budget)")
    monkeypatch.setattr(tum, "memory_budget", lambda: 10**9)
    monkeypatch.setattr(tum, "MAX_IMAGE_PIXELS", 48)
    assert tum.read_rgb_png(path.parent.parent / "rgb" / "0.png").shape == (H, W, 3)
    monkeypatch.setattr(tum, "MAX_IMAGE_PIXELS", 47)
    assert message(tum.read_depth_png, path, 5000.0) == (
        f"{path}: image is 8x6; expected a camera image of at most 47 pixels")


def test_image_files_that_are_missing_or_not_files(tmp_path: Path) -> None:
    from rgbd_mcl.datasets import tum

    missing = tmp_path / "none.png"
    assert message(tum.read_rgb_png, missing) == f"{missing}: no such image file"
    assert message(tum.image_size, missing) == f"{missing}: no such image file"
    assert message(tum.read_rgb_png, tmp_path).startswith(f"{tmp_path}: image file: ")
    assert message(tum.image_size, tmp_path).startswith(f"{tmp_path}: image file: ")
    (tmp_path / "text.png").write_text("not a png")
    assert message(tum.image_size, tmp_path / "text.png").startswith(f"{tmp_path / 'text.png'}: cannot read image header: ")


def test_colour_images_of_other_modes_become_rgb_and_depth_needs_one_channel(tmp_path: Path) -> None:
    from rgbd_mcl.datasets import tum

    grey = np.arange(48, dtype=np.uint8).reshape(H, W)
    Image.fromarray(grey, "L").save(tmp_path / "grey.png")
    rgb = tum.read_rgb_png(tmp_path / "grey.png")
    assert rgb.dtype == np.uint8 and rgb.shape == (H, W, 3) and rgb.flags.c_contiguous
    np.testing.assert_array_equal(rgb, np.repeat(grey[..., None], 3, axis=2))
    rgba = np.dstack([rgb_pixels(3), np.full((H, W), 7, np.uint8)])
    Image.fromarray(rgba, "RGBA").save(tmp_path / "rgba.png")
    np.testing.assert_array_equal(tum.read_rgb_png(tmp_path / "rgba.png"), rgb_pixels(3))
    Image.fromarray(rgb_pixels(2), "RGB").save(tmp_path / "rgb.png")
    assert message(tum.read_depth_png, tmp_path / "rgb.png", 1000.0) == (
        f"{tmp_path / 'rgb.png'}: depth image has mode 'RGB'; expected a 16-bit single-channel PNG")


def test_a_sixteen_bit_colour_image_is_refused_not_clipped(tmp_path: Path) -> None:
    # converted to RGB, every value above 255 became 255 without a word: a depth PNG given as colour
    from rgbd_mcl.datasets import tum

    Image.fromarray(np.full((H, W), 4000, np.uint16)).save(tmp_path / "deep.png")
    assert message(tum.read_rgb_png, tmp_path / "deep.png") == (
        f"{tmp_path / 'deep.png'}: colour image has mode 'I;16'; expected 8 bits a channel (RGB, RGBA, greyscale "
        f"or palette)")


def test_every_image_read_is_closed(tmp_path: Path, recwarn: pytest.WarningsRecorder) -> None:
    # an animated PNG keeps its file open for the later frames: left to the garbage collector, the user
    # saw "unclosed file" warnings
    import gc

    from rgbd_mcl.datasets import tum

    frames = [Image.fromarray(rgb_pixels(i), "RGB") for i in range(3)]
    frames[0].save(tmp_path / "anim.png", save_all=True, append_images=frames[1:])
    Image.fromarray(np.full((H, W), 4000, np.uint16)).save(tmp_path / "depth.png")
    for _ in range(3):
        np.testing.assert_array_equal(tum.read_rgb_png(tmp_path / "anim.png"), rgb_pixels(0))
        assert message(tum.read_depth_png, tmp_path / "anim.png", 1000.0).endswith("expected a 16-bit single-channel PNG")
        assert message(tum.read_rgb_png, tmp_path / "depth.png").endswith("greyscale or palette)")
    gc.collect()
    assert not [w for w in recwarn if issubclass(w.category, ResourceWarning)], [str(w.message) for w in recwarn]


@pytest.mark.parametrize(
    ("values", "warns"),
    [([0.1, 0.1, 0.1], False), ([20.0, 20.0], False), ([0.09, 0.09, 5.0], True), ([20.1, 20.1, 1.0], True),
     ([0.0, 0.0, 0.0, 0.5, 0.5], False), ([0.0, 0.0, 0.0], False), ([0.5, 1.0, 1.0], False)],
)
def test_depth_scale_check_reads_the_median_of_valid_depths(values, warns: bool) -> None:
    """Median valid (> 0) depth within [0.1, 20] m: no warning; outside: a warning naming the file, the
    median and the scale that would put it at 2 m."""
    from rgbd_mcl.datasets.tum import check_depth_scale

    depth = np.array(values, np.float32)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_depth_scale(depth, "d.png", 1000.0)
    if not warns:
        assert caught == []
        return
    (w,) = caught
    median = float(np.median(depth[depth > 0]))
    assert str(w.message) == (
        f"d.png: median depth {median:.3g} m with depth_scale 1000 looks wrong; TUM uses 5000 per metre, "
        f"millimetre PNGs 1000 (a scale near {1000.0 * median / 2.0:.3g} would give 2 m)")
    assert w.category is DepthScaleWarning


def test_dataset_options_are_checked_word_for_word(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    assert message(TumRgbd, root, groundtruth_frame="world") == (
        "groundtruth_frame: expected 'camera' or 'base', got 'world'")
    for scale in (0.0, -1.0, float("inf"), float("nan"), 1e-300, 0.5, 2e6):
        assert message(TumRgbd, root, depth_scale=scale) == (
            f"depth_scale: expected depth units per metre, from 1 to 1e+06, got {scale}")
    assert message(TumRgbd, root, T_base_camera=np.eye(3)) == "T_base_camera: expected a (4, 4) transform, got (3, 3)"
    ds = TumRgbd(root, T_base_camera=np.eye(4, dtype=int), depth_scale=1)
    assert ds.T_base_camera.dtype == np.float64 and ds.depth_scale == 1.0 and ds.groundtruth_frame == "camera"
    assert message(TumRgbd, root, max_dt=0.001) == (
        f"{root}: no colour and depth timestamps lie within max_dt=0.001 s of each other")


def test_groundtruth_in_the_base_frame_is_taken_as_it_is(tmp_path: Path) -> None:
    T_bc = matrix_from_xyz_rpy(np.array([0.1, 0.0, 0.5]), np.array([0.0, 0.2, 0.0]))
    root = make_tum(tmp_path / "seq")
    base = TumRgbd(root, T_base_camera=T_bc, groundtruth_frame="base")
    camera = TumRgbd(root, T_base_camera=T_bc)
    assert base.groundtruth_frame == "base"
    np.testing.assert_allclose(base.groundtruth()[:, 0, 3], 0.03 * np.arange(4), atol=1e-9)
    np.testing.assert_allclose(camera.groundtruth(), base.groundtruth() @ np.linalg.inv(T_bc), atol=1e-12)
    gt = base.groundtruth()
    gt[:] = 0.0  # a copy: the dataset's poses are not the caller's to change
    assert base.groundtruth()[0, 3, 3] == 1.0


def test_groundtruth_from_another_file_one_matching_pose_and_none(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    other = tmp_path / "other.txt"
    write_tum(other, Trajectory(np.array([10.031]), matrix_from_xyz_rpy(np.array([[5.0, 0, 0]]), np.zeros((1, 3)))))
    gt = TumRgbd(root, groundtruth=str(other)).groundtruth()
    assert np.isnan(gt[[0, 2, 3]]).all() and gt[1, 0, 3] == 5.0  # one pose, matched to frame 1 (10.03 s)
    assert message(TumRgbd, root, groundtruth=other, gt_max_dt=0.0001) == (
        f"{other}: no ground truth pose lies within 0.0001 s of a frame timestamp")
    (root / "groundtruth.txt").unlink()
    assert message(TumRgbd, root, groundtruth=True) == f"{root / 'groundtruth.txt'}: no such ground-truth file"


def test_odometry_file_is_read_at_every_frame(tmp_path: Path) -> None:
    """Frames at 10.00, 10.03, ... s, odometry 3 ms later: the first frame takes the first pose (3 ms
    before it, within the tolerance), the others are interpolated 90 % of the way between two samples."""
    root = make_tum(tmp_path / "seq")
    t = 10.0 + 0.03 * np.arange(4) + 0.003
    xyz = np.stack([2 * np.arange(4.0), np.zeros(4), np.zeros(4)], axis=1)
    write_tum(tmp_path / "odom.txt", Trajectory(t, matrix_from_xyz_rpy(xyz, np.zeros_like(xyz))))
    ds = TumRgbd(root, odometry=str(tmp_path / "odom.txt"), gt_max_dt=0.005)
    odom = ds.odometry()
    assert odom is not None and odom.shape == (4, 4, 4)
    np.testing.assert_allclose(odom[:, 0, 3], [0.0, 1.8, 3.8, 5.8], rtol=1e-9)
    odom[:] = 0.0
    assert ds.odometry()[1, 0, 3] != 0.0  # a copy
    assert message(TumRgbd, root, odometry=tmp_path / "odom.txt", gt_max_dt=0.002) == (
        f"{tmp_path / 'odom.txt'}: odometry must cover every frame (within 0.002 s)")
    write_tum(tmp_path / "late.txt", Trajectory(t + 1.0, matrix_from_xyz_rpy(xyz, np.zeros_like(xyz))))
    assert message(TumRgbd, root, odometry=tmp_path / "late.txt") == (
        f"{tmp_path / 'late.txt'}: no odometry pose lies within 0.02 s of a frame timestamp")
    write_tum(tmp_path / "short.txt", Trajectory(t[:3], matrix_from_xyz_rpy(xyz[:3], np.zeros((3, 3)))))
    assert message(TumRgbd, root, odometry=tmp_path / "short.txt", gt_max_dt=0.005) == (
        f"{tmp_path / 'short.txt'}: odometry must cover every frame (within 0.005 s)")


def test_depth_and_colour_sizes_are_compared_on_the_first_pair(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq")
    Image.fromarray(np.ones((H, W + 2), np.uint16)).save(root / "depth" / "0.png")
    assert message(TumRgbd, root) == (
        f"{root / 'depth' / '0.png'}: depth image is 10x6 but the colour image {root / 'rgb' / '0.png'} is 8x6; "
        "expected registered images of one size")


def test_intrinsics_given_as_values_presets_files_or_nothing(tmp_path: Path) -> None:
    root = make_tum(tmp_path / "seq", intrinsics=None)
    assert message(TumRgbd, root, intrinsics=Intrinsics(0.0, 1.0, 1.0, 1.0, W, H)) == (
        "intrinsics: expected finite, positive focal lengths, got fx=0.0 fy=1.0")
    assert message(TumRgbd, root) == (
        f"{root}: no intrinsics given and none of camera-intrinsics.txt, intrinsics.txt, camera.txt found here or "
        "in the parent folder; pass a file or one of the presets tum-default, tum-fr1, tum-fr2, tum-fr3, xtion")
    assert message(TumRgbd, root, intrinsics="tum-fr9") == (
        "intrinsics: 'tum-fr9' is neither a preset (tum-default, tum-fr1, tum-fr2, tum-fr3, xtion) nor a file; "
        "expected a preset or a text file holding a 3x3 matrix or one line 'fx fy cx cy [width height]'")
    assert message(TumRgbd, root, intrinsics=str(tmp_path)) == (
        f"intrinsics: {tmp_path} is not a regular file (a FIFO, device or folder); expected a text file holding a "
        "3x3 matrix or one line 'fx fy cx cy [width height]'")
    (tmp_path / "K.txt").write_text(K_LINE + "\n")
    assert TumRgbd(root, intrinsics=str(tmp_path / "K.txt")).intrinsics == Intrinsics(20.0, 21.0, 3.5, 2.5, W, H)
    (tmp_path / "tum-fr1").write_text(K_LINE + "\n")  # a file named like a preset: a Path is a file
    assert TumRgbd(root, intrinsics=tmp_path / "tum-fr1").intrinsics == Intrinsics(20.0, 21.0, 3.5, 2.5, W, H)
