"""Hostile files (issue 12, classes 2, 6, 7, 8): size bombs refused from their headers before anything is
allocated, colours read faithfully or refused, run folders unique under concurrency, a user's
``latest`` kept, an unwritable cache a warning. Memory is measured with tracemalloc around the read."""

from __future__ import annotations

import io
import os
import struct
import subprocess
import sys
import threading
import tracemalloc
import warnings
import zipfile
import zlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import plyfile
import pytest

from rgbd_mcl import _limits
from rgbd_mcl.datasets.tum import read_depth_png
from rgbd_mcl.errors import DatasetError, MapFormatError
from rgbd_mcl.map.io import read_map
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.pipeline.results import new_run_folder, unique_folder

BUDGET = 1 << 30  # as on a 4 GiB machine: the bombs below must fail against it without allocating it


@pytest.fixture(autouse=True)
def small_budget() -> object:
    _limits.set_memory_budget(BUDGET)
    yield
    _limits.set_memory_budget(None)


def refused_cheaply(read: object, path: Path, error: type[Exception], *expected: str) -> None:
    tracemalloc.start()
    try:
        with pytest.raises(error) as info:
            read(path)  # type: ignore[operator]
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 << 20, f"{peak:,} bytes allocated before the error"
    for text in expected:
        assert text in str(info.value), str(info.value)
    assert str(path) in str(info.value)


# ------------------------------------------------------------------------------------- 6: size bombs


def pcd_header(fields: str, size: str, type_: str, count: str, points: int, data: str) -> bytes:
    return (f"VERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {type_}\nCOUNT {count}\nWIDTH {points}\n"
            f"HEIGHT 1\nPOINTS {points}\nDATA {data}\n").encode()


def test_compressed_pcd_declaring_400_mb_is_refused_before_decompressing(tmp_path: Path) -> None:
    points = 400_000_000 // 16
    raw = points * 16
    body = struct.pack("<II", 4_500_000, raw) + b"\x00" * 4_500_000
    path = tmp_path / "bomb.pcd"
    path.write_bytes(pcd_header("x y z rgb", "4 4 4 4", "F F F F", "1 1 1 1", points, "binary_compressed") + body)
    refused_cheaply(read_map, path, MapFormatError, "points")


def test_pcd_count_of_a_trillion_is_refused_by_name(tmp_path: Path) -> None:
    path = tmp_path / "count.pcd"
    path.write_bytes(pcd_header("x y z rgb", "4 4 4 4", "F F F F", "1 1 1 1000000000000", 1, "binary") + b"\0" * 16)
    refused_cheaply(read_map, path, MapFormatError, "COUNT")


def npy_header(shape: tuple[int, ...]) -> bytes:
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return header.getvalue()


def test_npz_of_deflated_zeros_is_refused_before_inflating(tmp_path: Path) -> None:
    """Under 1 MB on disk, xyz of shape (2e7, 3) float64 (480 MB) once inflated, beside a real colour array."""
    path = tmp_path / "bomb.npz"
    chunk = b"\0" * (1 << 24)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("xyz.npy", "w", force_zip64=True) as f:
            f.write(npy_header((20_000_000, 3)))
            for _ in range(20_000_000 * 24 // len(chunk) + 1):
                f.write(chunk)
        zf.writestr("hsv.npy", npy_header((20_000_000, 3)))
    assert path.stat().st_size < 10 << 20
    refused_cheaply(read_map, path, MapFormatError, "inflates")


def test_npz_declaring_more_than_the_budget_is_refused_from_its_header(tmp_path: Path) -> None:
    path = tmp_path / "claim.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr("xyz.npy", npy_header((50_000_000, 3)) + bytes(4096))
        zf.writestr("hsv.npy", npy_header((50_000_000, 3)) + bytes(4096))
    refused_cheaply(read_map, path, MapFormatError, "memory budget")


def png(width: int, height: int) -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    row = b"\0" + b"\0" * (2 * width)
    idat = zlib.compress(row * 64, 9)  # a few rows: the header is what matters
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_png_of_12000_squared_is_refused_from_its_header(tmp_path: Path) -> None:
    path = tmp_path / "depth.png"
    path.write_bytes(png(12000, 12000))
    refused_cheaply(lambda p: read_depth_png(p, 1000.0), path, DatasetError, "12000x12000")


def test_fifo_as_depth_png_does_not_block(tmp_path: Path) -> None:
    fifo = tmp_path / "depth.png"
    os.mkfifo(fifo)
    error = error_without_blocking(lambda: read_depth_png(fifo, 1000.0), fifo)
    assert isinstance(error, DatasetError) and "regular file" in str(error)


def error_without_blocking(read: object, fifo: Path) -> BaseException | None:
    """What ``read()`` raises, run on a thread (a blocked open() cannot be interrupted); fails the test
    when it is still blocked after 10 s, after unblocking it with a writer."""
    errors: list[BaseException] = []

    def run() -> None:
        try:
            read()  # type: ignore[operator]
        except BaseException as e:  # noqa: BLE001 - handed to the test thread
            errors.append(e)

    reader = threading.Thread(target=run, daemon=True)
    reader.start()
    reader.join(10)
    if reader.is_alive():
        with open(fifo, "wb"):
            pass
        pytest.fail(f"reading the FIFO {fifo} blocked")
    return errors[0] if errors else None


def test_map_larger_than_the_budget_is_refused_before_reading(tmp_path: Path) -> None:
    _limits.set_memory_budget(1 << 16)
    path = tmp_path / "big.ply"
    write_ply_rows(path, np.zeros((5000, 3), np.float32), np.zeros((5000, 3), np.uint8), 5000)
    refused_cheaply(read_map, path, MapFormatError, "memory budget")


# ------------------------------------------------------------------------------------ 7: colours


def write_ply_rows(path: Path, xyz: np.ndarray, rgb: np.ndarray, declared: int, color_type: str = "u1") -> None:
    rows = np.empty(len(xyz), [("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                               ("red", color_type), ("green", color_type), ("blue", color_type)])
    for i, a in enumerate("xyz"):
        rows[a] = xyz[:, i]
    for i, c in enumerate(("red", "green", "blue")):
        rows[c] = rgb[:, i]
    buf = io.BytesIO()
    plyfile.PlyData([plyfile.PlyElement.describe(rows, "vertex")], byte_order="<").write(buf)
    data = buf.getvalue().replace(f"element vertex {len(xyz)}\n".encode(), f"element vertex {declared}\n".encode())
    path.write_bytes(data)


def points(n: int = 300) -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, (n, 3)).astype(np.float32)


def test_unit_float_colours_with_one_value_above_1_are_kept_not_divided(tmp_path: Path) -> None:
    rgb = np.random.default_rng(1).uniform(0.2, 1.0, (300, 3)).astype(np.float32)
    rgb[7, 0] = 1.0001
    path = tmp_path / "unit.ply"
    write_ply_rows(path, points(), rgb, 300, "<f4")
    with pytest.warns(UserWarning, match="clipped"):
        m = read_map(path)
    expected = ColorPointMap.from_rgb(points(), np.clip(rgb, 0, 1))
    np.testing.assert_allclose(m.hsv, expected.hsv, atol=1e-5)
    assert m.rgb.mean() > 100  # not black


def test_uint32_colours_in_0_255_are_read_as_bytes(tmp_path: Path) -> None:
    rgb = np.random.default_rng(2).integers(0, 256, (300, 3)).astype(np.uint32)
    path = tmp_path / "u32.ply"
    write_ply_rows(path, points(), rgb, 300, "<u4")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = read_map(path)
    np.testing.assert_array_equal(m.rgb, rgb.astype(np.uint8))


def test_uint32_colours_beyond_16_bits_are_refused(tmp_path: Path) -> None:
    rgb = np.full((300, 3), 70000, np.uint32)
    path = tmp_path / "u32big.ply"
    write_ply_rows(path, points(), rgb, 300, "<u4")
    with pytest.raises(MapFormatError, match="up to 70000"):
        read_map(path)


def test_float_colours_mixing_ranges_are_refused(tmp_path: Path) -> None:
    rgb = np.random.default_rng(3).uniform(0, 1, (300, 3)).astype(np.float32)
    rgb[0, 0] = 200.0
    path = tmp_path / "mixed.ply"
    write_ply_rows(path, points(), rgb, 300, "<f4")
    with pytest.raises(MapFormatError, match="mixes ranges"):
        read_map(path)


def test_float_colours_in_0_255_are_still_read(tmp_path: Path) -> None:
    rgb = np.random.default_rng(4).integers(0, 256, (300, 3)).astype(np.float32)
    path = tmp_path / "f255.ply"
    write_ply_rows(path, points(), rgb, 300, "<f4")
    np.testing.assert_array_equal(read_map(path).rgb, rgb.astype(np.uint8))


def test_binary_ply_with_a_body_longer_than_its_header_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "short.ply"
    write_ply_rows(path, points(), np.zeros((300, 3), np.uint8), 100)
    with pytest.raises(MapFormatError, match="200 rows more"):
        read_map(path)


# ----------------------------------------------------------------------------- 8: run folders


def _make(args: tuple[str, int]) -> list[str]:
    root, n = args
    return [unique_folder(root, "same-second").name for _ in range(n)]


def test_run_folders_are_unique_under_concurrency(tmp_path: Path) -> None:
    with ProcessPoolExecutor(4) as pool:
        names = [name for batch in pool.map(_make, [(str(tmp_path), 60)] * 4) for name in batch]
    assert len(names) == 240 and len(set(names)) == 240


def test_a_users_file_named_latest_is_never_replaced(tmp_path: Path) -> None:
    (tmp_path / "latest").write_text("my notes\n")
    with pytest.warns(UserWarning, match="not a symlink"):
        run = new_run_folder(tmp_path)
    assert (tmp_path / "latest").read_text() == "my notes\n" and run.is_dir()
    (tmp_path / "latest").unlink()
    (tmp_path / "latest").symlink_to(run.name)
    second = new_run_folder(tmp_path)
    assert (tmp_path / "latest").resolve() == second.resolve()


# ---------------------------------------------------------------------------------- 2: caches


def test_an_unwritable_map_cache_is_a_warning_and_the_map_is_built(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, room_map: ColorPointMap
) -> None:
    from rgbd_mcl.sim import mapping

    monkeypatch.setattr(mapping, "build_scene_map", lambda *a, **k: room_map)
    afile = tmp_path / "afile"
    afile.write_text("")
    with pytest.warns(UserWarning, match="cannot write the map cache"):
        cached = mapping.apartment_map_cached(mapping.MapConfig(), cache_dir=afile)
    assert cached.point_map is room_map and cached.path is None and afile.read_text() == ""


@pytest.mark.parametrize("cache", ["/dev/null/x", "/proc/rgbd-mcl"])
def test_numba_cache_goes_to_a_temporary_folder_when_the_cache_cannot_be_written(cache: str) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["RGBD_MCL_CACHE"] = cache
    code = "import os, rgbd_mcl; print(os.environ['NUMBA_CACHE_DIR'])"
    out = subprocess.run([sys.executable, "-c", code], check=False, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    folder = out.stdout.strip()
    import tempfile

    assert folder.startswith(tempfile.gettempdir()) and "site-packages" not in folder and "src" not in folder


# ------------------------------------------------------------------- 5: bounded text reads (library)


def test_trajectory_reads_refuse_devices_and_fifos_without_blocking(tmp_path: Path) -> None:
    from rgbd_mcl.trajectory import read_tum

    with pytest.raises(DatasetError, match="regular file"):
        read_tum("/dev/zero")
    fifo = tmp_path / "odometry.txt"
    os.mkfifo(fifo)
    error = error_without_blocking(lambda: read_tum(fifo), fifo)
    assert isinstance(error, DatasetError) and "regular file" in str(error)


def test_text_inputs_larger_than_the_budget_are_refused(tmp_path: Path) -> None:
    from rgbd_mcl.trajectory import read_tum

    _limits.set_memory_budget(1000)
    path = tmp_path / "long.txt"
    path.write_text("".join(f"{t}.0 0 0 0 0 0 0 1\n" for t in range(1, 200)))
    with pytest.raises(DatasetError, match="memory budget"):
        read_tum(path)


# ------------------------------------------------------------------------ 10: messages that mislead


def test_a_depth_image_smaller_than_the_colour_image_is_named(tmp_path: Path) -> None:
    """With a 3x3 intrinsics file the size comes from the first depth image; the error must name it,
    not the good colour image that disagrees with it later."""
    from PIL import Image

    from rgbd_mcl.datasets.tum import TumRgbd
    from tests.datasets.test_tum import make_tum

    root = make_tum(tmp_path / "seq", intrinsics="525 0 319.5\n0 525 239.5\n0 0 1")
    w, h = Image.open(root / "rgb/0.png").size
    Image.fromarray(np.zeros((h // 2, w // 2), np.uint16)).save(root / "depth/0.png")
    with pytest.raises(DatasetError) as info:
        TumRgbd(root)
    message = str(info.value)
    assert message.startswith(str(root / "depth/0.png")) and f"{w // 2}x{h // 2}" in message


def test_an_empty_map_names_its_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rgbd_mcl.cli import main
    from tests.datasets.test_tum import make_tum

    path = tmp_path / "nan.ply"
    write_ply_rows(path, np.full((10, 3), np.nan, np.float32), np.zeros((10, 3), np.uint8), 10)
    code = main(["localize", str(make_tum(tmp_path / "seq")), "--map", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and f"{path}: map is empty" in err, err


def test_topic_options_exist_and_are_refused_for_tum_folders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rgbd_mcl.cli import main
    from tests.datasets.test_tum import make_tum

    root = make_tum(tmp_path / "seq")
    (tmp_path / "m.ply").write_text("ply\n")
    code = main(["localize", str(root), "--map", str(tmp_path / "m.ply"), "--out", str(tmp_path / "o"),
                 "--depth-topic", "/camera/depth", "--odom-topic", "/odom"])
    err = capsys.readouterr().err
    assert code == 2 and "--depth-topic, --odom-topic: for ROS bags only" in err, err
    for command in (["localize", "--help"], ["map", "build", "--help"]):
        assert main(command) == 0
        out = capsys.readouterr().out
        assert all(f"--{t}-topic" in out for t in ("depth", "rgb", "camera-info", "odom"))


@pytest.mark.parametrize("where", ["/odom", "/tf_static"])
def test_a_zero_quaternion_in_a_bag_names_file_and_topic(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    pytest.importorskip("rosbags")
    from rgbd_mcl.datasets.rosbag import RosbagDataset
    from tests.datasets import test_rosbag as bags

    pose = bags._Msgs._pose
    method = "odometry" if where == "/odom" else "tf"
    original = getattr(bags._Msgs, method)

    def zero_pose(self: object, T: np.ndarray) -> object:
        p = pose(self, T)  # type: ignore[arg-type]
        p.orientation.x = p.orientation.y = p.orientation.z = p.orientation.w = 0.0
        return p

    def patched(self: object, *args: object) -> object:
        monkeypatch.setattr(bags._Msgs, "_pose", zero_pose)
        try:
            return original(self, *args)
        finally:
            monkeypatch.setattr(bags._Msgs, "_pose", pose)

    monkeypatch.setattr(bags._Msgs, method, patched)
    path = bags.write_bag(tmp_path / "run.bag", bags.Bag(ros=1))
    with pytest.raises(DatasetError) as info:
        RosbagDataset(path)
    assert f"{path}:{where}[0]" in str(info.value) and "zero quaternion" in str(info.value)


def test_the_depth_topic_option_resolves_an_ambiguous_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("rosbags")
    from rgbd_mcl.cli import main
    from tests.datasets import test_rosbag as bags

    spec = bags.Bag(depth_topic="/a/depth/img", rgb_topic="/a/color/img", extra_images=["/b/depth/img"])
    path = bags.write_bag(tmp_path / "run.bag", spec)
    (tmp_path / "m.ply").write_text("ply\n")
    argv = ["localize", str(path), "--map", str(tmp_path / "m.ply"), "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    assert "name it (--depth-topic)" in capsys.readouterr().err
    assert main([*argv, "--depth-topic", "/b/depth/img"]) == 2
    err = capsys.readouterr().err
    assert "name it" not in err and "m.ply: PLY header" in err, err  # past the topics, on to the (stub) map


@pytest.mark.parametrize("which", ["/dev/zero", "fifo"])
def test_intrinsics_from_a_device_or_fifo_fail_fast(tmp_path: Path, which: str) -> None:
    from tests.cli._child import run_forked
    from tests.datasets.test_tum import make_tum

    root = make_tum(tmp_path / "seq", intrinsics=None)
    path = which
    if which == "fifo":
        path = str(tmp_path / "fifo")
        os.mkfifo(path)
    (tmp_path / "m.ply").write_text("ply\n")
    result = run_forked(["localize", str(root), "--map", str(tmp_path / "m.ply"), "--out", str(tmp_path / "o"),
                         "--intrinsics", path], seconds=20)
    assert result.code == 2 and "Traceback" not in result.err and path in result.err, result
    assert "regular file" in result.err, result.err
