"""Bad input through the command line: one line naming the file or field and what was expected, exit code
2, no traceback. Frames with too few valid points only predict and are counted; a wrong depth scale is
detected and named. Runs ``rgbd-mcl localize`` in-process on a small ray-cast room written as TUM files
(the room of test_localization), each case on a copy broken in one way."""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import struct
import tracemalloc
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from PIL import Image

from rgbd_mcl.cli import main
from rgbd_mcl.datasets.tum import read_depth_png, read_index, read_intrinsics
from rgbd_mcl.errors import DatasetError, MapFormatError
from rgbd_mcl.map.io import read_map, write_map, write_pcd, write_ply
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.pipeline.localize import sample_observation
from rgbd_mcl.trajectory import Trajectory, read_tum, write_tum
from tests.builders import T_BC, K, render, route

N = 10
STAMPS = 1.0 + 0.1 * np.arange(N)


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory, room_map: ColorPointMap) -> Path:
    """A TUM folder (millimetre depth PNGs, camera = base, ground truth used as odometry) and its map."""
    root = tmp_path_factory.mktemp("clean")
    seq = root / "seq"
    (seq / "rgb").mkdir(parents=True)
    (seq / "depth").mkdir()
    T_world_camera = route(N) @ T_BC
    for i, T in enumerate(T_world_camera):
        depth, rgb = render(T)
        Image.fromarray(rgb, "RGB").save(seq / f"rgb/{i:03d}.png")
        Image.fromarray(np.round(depth * 1000.0).astype(np.uint16)).save(seq / f"depth/{i:03d}.png")
    (seq / "rgb.txt").write_text("".join(f"{t:.6f} rgb/{i:03d}.png\n" for i, t in enumerate(STAMPS)))
    (seq / "depth.txt").write_text(
        "".join(f"{t + 0.002:.6f} depth/{i:03d}.png\n" for i, t in enumerate(STAMPS))
    )
    (seq / "intrinsics.txt").write_text(f"{K.fx} {K.fy} {K.cx} {K.cy} {K.width} {K.height}\n")
    write_tum(seq / "groundtruth.txt", Trajectory(STAMPS, T_world_camera))
    write_map(root / "map.ply", room_map)
    return root


@pytest.fixture
def case(clean: Path, tmp_path: Path) -> Path:
    """A fresh copy of the clean inputs, to break."""
    shutil.copytree(clean, tmp_path / "in")
    return tmp_path / "in"


def localize_args(root: Path, *extra: str, depth_scale: str = "1000") -> list[str]:
    seq = root / "seq"
    args = [
        "localize",
        str(seq),
        "--map",
        str(root / "map.ply"),
        "--odometry",
        str(seq / "groundtruth.txt"),
        "--depth-scale",
        depth_scale,
        "--state",
        "6dof",
        "--particles",
        "50",
        "--points",
        "100",
        "--out",
        str(root / "runs"),
        "-q",
    ]
    return args + list(extra)


def bad(capsys: pytest.CaptureFixture[str], argv: list[str], *expected: str) -> str:
    """Run the CLI, expect exit code 2 and one error line holding every ``expected`` text."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("rgbd-mcl: error:")]
    assert len(lines) == 1, err
    for text in expected:
        assert text in lines[0], (text, lines[0])
    return lines[0]


def ok(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    return out, err


def png(width: int, height: int, idat: bytes = b"") -> bytes:
    """A PNG file of 16-bit grey pixels whose header declares width x height (pixels need not follow)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(idat))
        + chunk(b"IEND", b"")
    )


def test_clean_inputs_localize(clean: Path, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    shutil.copytree(clean, tmp_path / "in")
    out, err = ok(capsys, localize_args(tmp_path / "in"))
    assert "ATE RMSE" in out and "warning" not in err


# ------------------------------------------------------------------------------------ missing files


def test_missing_files(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = case / "seq"
    bad(
        capsys,
        ["localize", str(case / "nope"), *localize_args(case)[2:]],
        "nope",
        "no such dataset",
    )
    bad(capsys, localize_args(case, "--map", str(case / "none.ply")), "none.ply", "no such map file")
    bad(
        capsys, localize_args(case, "--odometry", str(case / "odo.txt")), "odo.txt", "no such trajectory file"
    )
    bad(capsys, localize_args(case, "--config", str(case / "c.json")), "c.json", "no such configuration file")
    (seq / "depth/004.png").unlink()
    bad(capsys, localize_args(case), "depth/004.png", "no such image file")
    (seq / "intrinsics.txt").unlink()
    bad(capsys, localize_args(case), "no intrinsics given", "intrinsics.txt")
    (seq / "depth.txt").unlink()
    bad(capsys, localize_args(case), "depth.txt", "no such index file")
    bad(
        capsys,
        ["eval", str(case / "none.txt"), str(seq / "groundtruth.txt")],
        "none.txt",
        "no such trajectory",
    )


# ------------------------------------------------------------------------------------ garbled files


def test_garbled_files(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = case / "seq"
    (case / "garbled.ply").write_bytes(b"plx\x00\x01binary rubbish")
    bad(
        capsys,
        localize_args(case, "--map", str(case / "garbled.ply")),
        "garbled.ply",
        "expected it to start with 'ply'",
    )
    (case / "odo.txt").write_bytes(b"\xff\xfe\x00 not text")
    bad(capsys, localize_args(case, "--odometry", str(case / "odo.txt")), "odo.txt", "not UTF-8")
    (case / "odo3.txt").write_text("1.0 2.0 3.0\n")
    bad(capsys, localize_args(case, "--odometry", str(case / "odo3.txt")), "odo3.txt:1", "expected 8")
    (case / "c.json").write_text("{not json")
    bad(capsys, localize_args(case, "--config", str(case / "c.json")), "c.json", "JSON")
    (seq / "depth/002.png").write_bytes(b"GIF89a, not a PNG at all")
    bad(capsys, localize_args(case), "depth/002.png", "cannot decode image")
    (seq / "intrinsics.txt").write_text("fx=48 fy=48\n")
    bad(capsys, localize_args(case), "intrinsics.txt:1", "non-numeric")
    with (seq / "rgb.txt").open("a") as f:
        f.write("9.0 rgb/000.png extra-column\n")
    bad(capsys, localize_args(case), "rgb.txt:11", "expected 2 (timestamp path)")


def test_truncated_png_mid_run_fails_cleanly(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    depth = case / "seq/depth/006.png"
    depth.write_bytes(depth.read_bytes()[:200])
    bad(capsys, localize_args(case), "depth/006.png", "cannot decode image (truncated")
    # the frames before it were written as they were localized, and the summary says what happened;
    # `latest` does not move to a run that failed
    assert not (case / "runs/latest").exists()
    (run,) = [p for p in (case / "runs").iterdir() if p.is_dir()]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "failed" and "006.png" in summary["error"]
    assert len(read_tum(run / "trajectory.txt")) == summary["iterations"] == 6


def test_png_declaring_a_huge_image_is_refused(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (case / "seq/depth/000.png").write_bytes(png(40000, 40000, b"\0" * 64))
    bad(capsys, localize_args(case), "depth/000.png", "decompression bomb")


# ------------------------------------------------------------------------------------ depth values


def test_depth_in_the_wrong_scale_is_detected(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # millimetre PNGs read as metres: a median depth of kilometres warns, and the map check says why
    code = main(localize_args(case, depth_scale="1"))
    _, err = capsys.readouterr()
    assert code == 2 and "Traceback" not in err
    assert "rgbd-mcl: warning:" in err and "median depth" in err and "depth_scale 1 looks wrong" in err
    assert "depths times 0.001 it would overlap" in err
    # millimetre PNGs read with TUM's 5000 per metre: plausible depths, but the frame misses the map
    line = bad(capsys, localize_args(case, depth_scale="5000"), "does not overlap", "depth scale looks wrong")
    assert "depths times 5 it would overlap" in line
    assert not (case / "runs").exists()  # refused by the checks before the run: no run folder


def test_nan_inf_zero_and_negative_depth_are_no_reading() -> None:
    depth, rgb = render(route(1)[0] @ T_BC)
    depth[:10] = np.nan
    depth[10:20] = np.inf
    depth[20:30] = 0.0
    depth[30:35] = -1.0
    obs = sample_observation(depth, rgb, K, 150, np.random.default_rng(0))
    assert len(obs) == 150 and np.isfinite(obs.points).all()
    rows = np.round(obs.points[:, 1] * K.fy / obs.points[:, 2] + K.cy)
    assert (rows >= 35).all()  # only the valid rows below the broken band
    empty = sample_observation(np.full_like(depth, np.nan), rgb, K, 150, np.random.default_rng(0))
    assert len(empty) == 0


def test_frames_with_too_few_valid_points_only_predict(
    case: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for i in (3, 4):
        Image.fromarray(np.zeros((K.height, K.width), np.uint16)).save(case / f"seq/depth/{i:03d}.png")
    sparse = np.zeros((K.height, K.width), np.uint16)
    sparse[20, :5] = 2000  # 5 valid pixels: fewer than a tenth of --points
    Image.fromarray(sparse).save(case / "seq/depth/005.png")
    out, err = ok(capsys, localize_args(case, "--json", str(case / "s.json")))
    assert "3 frames predicted only" in out
    assert "3 of 10 frames had fewer than 10 valid points and only predicted (first: frame 3)" in err
    summary = json.loads((case / "s.json").read_text())
    assert summary["predict_only_frames"] == 3 and summary["frames"] == N
    records = [json.loads(line) for line in ((case / "runs/latest").resolve() / "iterations.jsonl").open()]
    assert [r["points"] for r in records][2:7] == [100, 0, 0, 0, 100]


# ------------------------------------------------------------------------------ sizes and timestamps


def test_image_size_not_matching_the_intrinsics(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = case / "seq"
    (seq / "intrinsics.txt").write_text(f"{K.fx} {K.fy} {K.cx} {K.cy} 640 480\n")
    bad(capsys, localize_args(case), "depth/000.png", "image is 64x48 but the intrinsics expect 640x480")
    (seq / "intrinsics.txt").write_text(f"{K.fx} {K.fy} {K.cx} {K.cy} {K.width} {K.height}\n")
    Image.fromarray(np.zeros((24, 32, 3), np.uint8), "RGB").save(seq / "rgb/007.png")
    bad(capsys, localize_args(case), "rgb/007.png", "image is 32x24 but the intrinsics expect 64x48")


def test_timestamps_out_of_order(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = case / "seq"
    lines = (seq / "groundtruth.txt").read_text().splitlines(keepends=True)
    lines[3], lines[4] = lines[4], lines[3]
    (case / "odo.txt").write_text("".join(lines))
    bad(capsys, localize_args(case, "--odometry", str(case / "odo.txt")), "odo.txt:5", "strictly increasing")
    lines = (seq / "rgb.txt").read_text().splitlines(keepends=True)
    lines[1], lines[2] = lines[2], lines[1]
    (seq / "rgb.txt").write_text("".join(lines))
    bad(capsys, localize_args(case), "rgb.txt:3", "increasing order")


def test_gaps_in_odometry(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = (case / "seq/groundtruth.txt").read_text().splitlines(keepends=True)
    (case / "odo.txt").write_text("".join(lines[:4] + lines[9:]))  # header + frames 0-2, then 8-9: 0.6 s apart
    bad(
        capsys,
        localize_args(case, "--odometry", str(case / "odo.txt")),
        "odometry covers 5 of 10 frames",
        "has no pose",
        "in a gap over 0.5 s",
        "frame 3 at t=1.3",
    )
    assert not (case / "runs").exists()


def test_odometry_no_robot_drives_is_refused(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # one pose 1000 m off: the run went on, 969 m ATE, its particles carried off the map and left there
    lines = (case / "seq/groundtruth.txt").read_text().splitlines(keepends=True)
    row = lines[5].split()
    lines[5] = " ".join([row[0], "1000", *row[2:]]) + "\n"
    (case / "odo.txt").write_text("".join(lines))
    bad(capsys, localize_args(case, "--odometry", str(case / "odo.txt")), "--odometry: moves ",
        "between the frames at t=1.300000 and t=1.400000 s", "at most 20 m/s")
    assert not (case / "runs").exists()


def test_more_points_than_a_frame_has_pixels_is_refused(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pixels = K.width * K.height  # every frame only predicted: a tenth of --points was more than it had
    args = [a if a != "100" else str(pixels + 1) for a in localize_args(case)]
    bad(capsys, args, f"points: {pixels + 1:,} per frame, more than the {pixels:,} pixels", "(--points)")


def test_a_byte_order_mark_is_read_as_editors_write_it(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = case / "seq"
    for name in ("rgb.txt", "depth.txt", "intrinsics.txt", "groundtruth.txt"):  # before: "2 columns" and such
        (seq / name).write_bytes(b"\xef\xbb\xbf# saved by Notepad\r\n" + (seq / name).read_bytes())
    out, _ = ok(capsys, localize_args(case))
    assert "ATE RMSE" in out


# ------------------------------------------------------------------------------------------- maps


def test_empty_map_and_map_without_colour(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = ColorPointMap(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
    write_ply(case / "empty.ply", empty)
    bad(
        capsys,
        localize_args(case, "--map", str(case / "empty.ply")),
        "map is empty",
        "expected at least one point",
    )
    xyz = read_map(case / "map.ply").xyz
    header = f"ply\nformat ascii 1.0\nelement vertex {len(xyz)}\n" + "".join(
        f"property float {a}\n" for a in "xyz"
    )
    header += "end_header\n"
    (case / "grey.ply").write_text(header + "".join(f"{x} {y} {z}\n" for x, y, z in xyz))
    bad(capsys, localize_args(case, "--map", str(case / "grey.ply")), "map has no colour", "--no-color")
    ok(capsys, localize_args(case, "--map", str(case / "grey.ply"), "--no-color"))


def test_ply_and_pcd_with_unexpected_properties(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (case / "list.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\n"
        "property float y\nproperty float z\nend_header\n2 1 2 3 4\n"
    )
    bad(
        capsys,
        localize_args(case, "--map", str(case / "list.ply")),
        "list.ply",
        "'x' is a list; expected a numeric",
    )
    (case / "noz.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n"
    )
    bad(capsys, localize_args(case, "--map", str(case / "noz.ply")), "noz.ply", "lacks ['z']")
    (case / "face.ply").write_text(
        "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n"
    )
    bad(capsys, localize_args(case, "--map", str(case / "face.ply")), "face.ply", "no 'vertex' element")
    (case / "q.pcd").write_text("FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nDATA ascii\n1 2 3\n")
    bad(capsys, localize_args(case, "--map", str(case / "q.pcd")), "q.pcd", "TYPE Q SIZE 4; expected F4/F8")
    (case / "noy.pcd").write_text("FIELDS x q z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n")
    bad(capsys, localize_args(case, "--map", str(case / "noy.pcd")), "noy.pcd", "lacks fields ['y']")
    bad(
        capsys,
        localize_args(case, "--map", str(case / "seq/rgb.txt")),
        "rgb.txt",
        "expected .ply, .pcd, .npz, .las or .laz",
    )


def test_truncated_map_bodies(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = read_map(case / "map.ply")
    data = (case / "map.ply").read_bytes()
    (case / "cut.ply").write_bytes(data[: len(data) - 100])
    bad(capsys, localize_args(case, "--map", str(case / "cut.ply")), "cut.ply", "truncated file")
    for encoding in ("ascii", "binary", "binary_compressed"):
        write_pcd(case / "full.pcd", m, data=encoding)
        data = (case / "full.pcd").read_bytes()
        (case / f"cut_{encoding}.pcd").write_bytes(data[: len(data) - 50])
        bad(capsys, localize_args(case, "--map", str(case / f"cut_{encoding}.pcd")), f"cut_{encoding}.pcd")


# ------------------------------------------------------------------------------------- safe loading


def test_header_declaring_1e12_points_fails_before_allocating(
    case: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    n = 10**12
    (case / "huge.ply").write_bytes(
        f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n".encode()
        + bytes(120)
    )
    (case / "huge.pcd").write_bytes(
        f"FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nWIDTH {n}\nPOINTS {n}\nDATA binary\n".encode()
        + bytes(160)
    )
    tracemalloc.start()
    try:
        bad(
            capsys,
            localize_args(case, "--map", str(case / "huge.ply")),
            "huge.ply",
            "declares elements needing",
        )
        bad(capsys, localize_args(case, "--map", str(case / "huge.pcd")), "huge.pcd", f"declares {n} points")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20  # the room's frames and map, never 12 TB


class _Marker:
    """Unpickling this creates ``path``: proof that a loader ran pickled code."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self) -> tuple[object, tuple[str, ...]]:
        return os.mkdir, (str(self.path),)


def test_npz_files_are_never_unpickled(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rgbd_mcl.sim.mapping import _load

    marker = case / "pwned"
    evil = np.empty((1, 3), dtype=object)
    evil[0, 0] = _Marker(marker)
    np.savez(case / "evil.npz", xyz=evil, hsv=np.zeros((1, 3), np.float32))
    bad(capsys, localize_args(case, "--map", str(case / "evil.npz")), "evil.npz", "not a valid .npz map")
    assert _load(case / "evil.npz") is None  # the simulator's map cache treats it as damaged
    assert not marker.exists()
    # a member whose .npy header declares 10^12 points is refused before numpy allocates
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f4", "fortran_order": False, "shape": (10**12, 3)}
    )
    with zipfile.ZipFile(case / "huge.npz", "w") as zf:
        zf.writestr("xyz.npy", header.getvalue() + bytes(48))
    tracemalloc.start()
    try:
        bad(
            capsys,
            localize_args(case, "--map", str(case / "huge.npz")),
            "huge.npz",
            "declares shape (1000000000000, 3)",
        )
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20


# ------------------------------------------------------------------ fuzzing the parsers not fuzzed elsewhere
# (PLY and PCD: tests/map/test_io.py; TUM trajectories: tests/test_trajectory.py)

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
WORDS = st.lists(
    st.sampled_from(["1.5", "-2", "nan", "inf", "1e400", "rgb/0.png", "#", "x", "", "0", "3 3"]), max_size=6
).map(" ".join)


@FUZZ
@given(lines=st.lists(WORDS, max_size=6), raw=st.binary(max_size=32))
@example(lines=["1.5 1.5 1.5 1.5 nan 1.5"], raw=b"")  # found by this test: a NaN image size
def test_fuzz_index_and_intrinsics_files_raise_only_dataset_error(
    tmp_path: Path, lines: list[str], raw: bytes
) -> None:
    path = tmp_path / "fuzz.txt"
    path.write_bytes("\n".join(lines).encode() + raw)
    for parse in (read_index, lambda p: read_intrinsics(p, 64, 48)):
        with contextlib.suppress(DatasetError):
            parse(path)


EDITS = st.lists(st.tuples(st.integers(0, 10**5), st.integers(0, 255)), max_size=4)


@FUZZ
@given(edits=EDITS, keep=st.one_of(st.just(1.0), st.floats(0.0, 1.0)))
def test_fuzz_png_and_npz_raise_only_package_errors(
    clean: Path, tmp_path: Path, edits: list[tuple[int, int]], keep: float
) -> None:
    def mutated(data: bytes) -> bytes:
        buf = bytearray(data)
        for pos, value in edits:
            buf[pos % len(buf)] = value
        return bytes(buf[: round(keep * len(buf))])

    depth = tmp_path / "d.png"
    depth.write_bytes(mutated((clean / "seq/depth/000.png").read_bytes()))
    with contextlib.suppress(DatasetError):
        read_depth_png(depth, 1000.0)
    npz = tmp_path / "m.npz"
    if not (tmp_path / "seed.npz").exists():
        write_map(tmp_path / "seed.npz", read_map(clean / "map.ply"))
    npz.write_bytes(mutated((tmp_path / "seed.npz").read_bytes()))
    with contextlib.suppress(MapFormatError):
        read_map(npz)
