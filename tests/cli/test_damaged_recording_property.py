"""Property: a whole `localize` run on a recording with one damaged file (any of its lists, trajectories,
calibration files, images or its map: bytes changed, lines lost, doubled or swapped, the file cut short)
either localizes (exit 0, a finished run folder) or refuses in one line naming what it could not use (exit
2); never a traceback, a hang, an exhausted address space or a run folder left "running". Each example is
a forked child (tests/cli/_child.py) under a time and memory limit."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rgbd_mcl.pipeline.localize  # noqa: F401 - loaded once here, not in every child
from rgbd_mcl.cli import main
from tests.cli._child import run_forked

FRAMES = 8
TEXT_FILES = ("rgb.txt", "depth.txt", "groundtruth.txt", "odometry.txt", "base_to_camera.txt", "intrinsics.txt")
BINARY_FILES = ("map.ply", "rgb/*.png", "depth/*.png")


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The quick route's first frames at 80x60, with a 5 cm map built from them."""
    folder = tmp_path_factory.mktemp("damaged") / "rec"
    assert main(["sim", "export", str(folder), "--frames", str(FRAMES), "--stride", "8", "--no-map", "-q"]) == 0
    assert main(["map", "build", str(folder), "--base-to-camera", str(folder / "base_to_camera.txt"),
                 "-o", str(folder / "map.ply"), "--voxel", "0.05", "--stride", "1", "-q"]) == 0
    return folder


def damage_text(data: bytes, draw: st.DrawFn) -> bytes:
    lines = data.split(b"\n")
    how = draw(st.sampled_from(["drop", "double", "swap", "edit", "cut", "replace"]))
    i = draw(st.integers(0, max(len(lines) - 1, 0)))
    if how == "drop":
        del lines[i]
    elif how == "double":
        lines.insert(i, lines[i])
    elif how == "swap":
        j = draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
    elif how == "replace":
        lines[i] = draw(st.sampled_from([b"nan nan nan", b"1e309 0 0 0 0 0 0 1", b"# only a comment", b"",
                                          b"0 0 0 0 0 0 0 0", b"-1 x y", b"\xff\xfe", b"1 2 3 4 5 6 7 8 9 10"]))
    else:
        return damage_bytes(data, draw, how)
    return b"\n".join(lines)


def damage_bytes(data: bytes, draw: st.DrawFn, how: str | None = None) -> bytes:
    how = how or draw(st.sampled_from(["edit", "cut"]))
    buf = bytearray(data)
    if how == "cut" or not buf:
        return bytes(buf[: draw(st.integers(0, max(len(buf) - 1, 0)))])
    for _ in range(draw(st.integers(1, 6))):
        buf[draw(st.integers(0, len(buf) - 1))] = draw(st.integers(0, 255))
    return bytes(buf)


@st.composite
def damaged_copy(draw: st.DrawFn, source: Path, into: Path) -> str:
    """Copy ``source`` into ``into`` with one file damaged; returns what was damaged and how, for the report."""
    shutil.copytree(source, into)
    pattern = draw(st.sampled_from(TEXT_FILES + BINARY_FILES))
    target = sorted(into.glob(pattern))[draw(st.integers(0, FRAMES - 1))] if "*" in pattern else into / pattern
    data = target.read_bytes()
    damaged = damage_text(data, draw) if pattern in TEXT_FILES else damage_bytes(data, draw)
    target.write_bytes(damaged)
    return f"{target.relative_to(into)} ({len(data)} -> {len(damaged)} bytes)"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_damaged_recording_localizes_or_is_refused_in_one_line(recording: Path, data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        rec, runs = Path(tmp) / "rec", Path(tmp) / "runs"
        what = data.draw(damaged_copy(recording, rec))
        argv = ["localize", str(rec), "--map", str(rec / "map.ply"), "--odometry", str(rec / "odometry.txt"),
                "--base-to-camera", str(rec / "base_to_camera.txt"), "--out", str(runs), "-q", "--no-plots",
                "--particles", "30", "--points", "60"]
        result = run_forked(argv, seconds=60)
        report = (what, result.code, result.err[-2000:])
        assert result.code in (0, 2), report
        assert "Traceback" not in result.err and "out of memory" not in result.err, report
        if result.code == 2:
            errors = [line for line in result.err.splitlines() if line.startswith("rgbd-mcl: error: ")]
            assert len(errors) == 1 and result.err.strip().endswith(errors[0]), report
        for summary in runs.glob("*/summary.json"):
            status = json.loads(summary.read_text())["status"]
            assert status == ("done" if result.code == 0 else "failed"), (*report, status)
