"""LAS/LAZ maps: files as laspy (the scanners' reference library) writes them, round trips, errors, fuzz."""

from __future__ import annotations

import struct
import sys
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rgbd_mcl.errors import MapFormatError
from rgbd_mcl.map.io import read_las, read_map, write_map
from rgbd_mcl.map.point_map import ColorPointMap
from tests.cli._child import run_forked_call

laspy = pytest.importorskip("laspy")


def scanner_file(path: Path, xyz: np.ndarray, rgb16: np.ndarray | None, point_format: int = 3) -> None:
    """A LAS/LAZ written by laspy the way a scanner's export does: georeferenced offsets, mm scales."""
    header = laspy.LasHeader(point_format=point_format, version="1.4" if point_format >= 6 else "1.2")
    header.offsets = np.floor(xyz.min(axis=0))
    header.scales = np.full(3, 1e-3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if rgb16 is not None:
        las.red, las.green, las.blue = rgb16[:, 0], rgb16[:, 1], rgb16[:, 2]
    las.write(str(path))


def sample(n: int = 500, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xyz = np.round(rng.uniform([100.0, 200.0, 0.0], [140.0, 230.0, 12.0], (n, 3)), 3)
    return xyz, rng.integers(0, 65536, (n, 3)).astype(np.uint16)


@pytest.mark.parametrize("suffix", [".las", ".laz"])
@pytest.mark.parametrize("point_format", [2, 3, 7])
def test_reads_what_laspy_writes(tmp_path: Path, suffix: str, point_format: int) -> None:
    xyz, rgb16 = sample()
    path = tmp_path / f"scan{suffix}"
    scanner_file(path, xyz, rgb16, point_format)
    m = read_map(path)
    np.testing.assert_allclose(m.xyz, xyz.astype(np.float32), atol=1e-5)
    expected = ColorPointMap.from_rgb(xyz, rgb16 / 65535.0)
    np.testing.assert_allclose(m.hsv, expected.hsv, atol=1e-6)


def test_round_trip_through_las_and_laz(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    m = ColorPointMap.from_rgb(rng.uniform(-5, 5, (400, 3)), rng.integers(0, 256, (400, 3)).astype(np.uint8))
    for suffix in (".las", ".laz"):
        write_map(tmp_path / f"m{suffix}", m)
        back = read_map(tmp_path / f"m{suffix}")
        np.testing.assert_allclose(back.xyz, m.xyz, atol=6e-5)  # 0.1 mm scale
        np.testing.assert_array_equal(back.rgb, m.rgb)
        with laspy.open(str(tmp_path / f"m{suffix}")) as reader:  # and laspy reads ours
            assert reader.header.point_count == len(m)
    assert not list(tmp_path.glob("*.tmp*"))


def test_eight_bit_colours_in_sixteen_bit_fields_are_read_as_such(tmp_path: Path) -> None:
    xyz, _ = sample(50)
    rgb8 = np.random.default_rng(2).integers(0, 256, (50, 3)).astype(np.uint16)
    scanner_file(tmp_path / "cc.las", xyz, rgb8)
    with pytest.warns(UserWarning, match="within 0..255; read as 8-bit"):
        m = read_las(tmp_path / "cc.las")
    np.testing.assert_array_equal(m.rgb, rgb8)


def test_colourless_point_format_needs_allow_no_color(tmp_path: Path) -> None:
    xyz, _ = sample(20)
    scanner_file(tmp_path / "grey.las", xyz, None, point_format=1)
    with pytest.raises(MapFormatError, match=r"grey\.las: no colour dimensions \(point format 1"):
        read_map(tmp_path / "grey.las")
    assert len(read_map(tmp_path / "grey.las", allow_no_color=True)) == 20


def test_a_header_claiming_more_points_than_the_file_holds_fails_before_decoding(tmp_path: Path) -> None:
    xyz, rgb16 = sample(100)
    path = tmp_path / "big.las"
    scanner_file(path, xyz, rgb16)
    data = bytearray(path.read_bytes())
    data[107:111] = (10**7).to_bytes(4, "little")  # LAS 1.2 legacy point count
    path.write_bytes(bytes(data))
    tracemalloc.start()
    try:
        with pytest.raises(MapFormatError, match=r"big\.las: LAS header declares 10,000,000 points"):
            read_las(path)
        assert tracemalloc.get_traced_memory()[1] < 50 << 20
    finally:
        tracemalloc.stop()


def test_missing_laspy_is_named_with_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    xyz, rgb16 = sample(10)
    scanner_file(tmp_path / "m.las", xyz, rgb16)
    monkeypatch.setitem(sys.modules, "laspy", None)
    with pytest.raises(MapFormatError, match=r"pip install 'rgbd-mcl\[las\]'"):
        read_map(tmp_path / "m.las")


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("las_fuzz")
    xyz, rgb16 = sample(15, seed=3)
    for suffix in (".las", ".laz"):
        scanner_file(d / f"seed{suffix}", xyz, rgb16)
    return d


FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def only_map_errors(path: Path) -> None:
    """read_las in a forked child whose address space may grow by at most 1 GiB (tests/cli/_child.py): a
    damaged file must end in MapFormatError, never in another exception, a MemoryError or a decoder's
    abort (lazrs aborts the process when an allocation fails)."""

    def read() -> int:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                read_las(path)
        except MapFormatError as e:
            return 3 if isinstance(e.__cause__, MemoryError) else 0
        return 0

    result = run_forked_call(read, seconds=30)
    assert result.code == 0, {3: "a MemoryError", 1: f"another exception: {result.err[-300:]}", -6: "an abort",
                              -9: "a hang"}.get(result.code, f"exit {result.code}")


@FUZZ
@given(data=st.binary(max_size=800), prefix=st.sampled_from([b"", b"LASF"]))
def test_fuzz_random_bytes(seeds: Path, data: bytes, prefix: bytes) -> None:
    path = seeds / "random.las"
    path.write_bytes(prefix + data)
    only_map_errors(path)


@FUZZ
@given(suffix=st.sampled_from([".las", ".laz"]),
       edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
       cut=st.integers(0, 2000))
def test_fuzz_mutated(seeds: Path, suffix: str, edits: list[tuple[int, int]], cut: int) -> None:
    buf = bytearray((seeds / f"seed{suffix}").read_bytes())
    for pos, value in edits:
        buf[pos % len(buf)] = value
    path = seeds / f"mutated{suffix}"
    path.write_bytes(bytes(buf[:cut]) if cut < len(buf) else bytes(buf))
    only_map_errors(path)


def chunk_table_count_byte(data: bytes) -> int:
    """The high byte of the LAZ chunk table's chunk count (the table's offset opens the point data)."""
    (offset,) = struct.unpack_from("<I", data, 96)
    (table,) = struct.unpack_from("<q", data, offset)
    return table + 7


@pytest.mark.parametrize(("suffix", "where", "message"), [
    (".las", lambda data: 99, "does not fit the file"),  # offset to the points: ~4 GB
    (".las", lambda data: 103, "does not fit the file"),  # VLR count: ~4e9
    (".laz", lambda data: 227 + 54 + 15, "LAZ chunks of"),  # laszip VLR chunk size: ~4e9 points
    (".laz", chunk_table_count_byte, "LAZ chunk table"),  # chunk table: ~4e9 chunks
])
def test_sizes_a_decoder_would_reserve_are_checked_first(seeds: Path, suffix: str, where: object, message: str) -> None:
    data = bytearray((seeds / f"seed{suffix}").read_bytes())
    data[where(data)] = 0xF0  # type: ignore[operator]
    path = seeds / f"sizes{suffix}"
    path.write_bytes(bytes(data))
    only_map_errors(path)  # bounded: without the checks lazrs aborts on a 30-50 GB reservation
    with pytest.raises(MapFormatError, match=message):
        read_las(path)


def test_a_scan_kept_in_its_survey_frame_is_said_to_lose_precision(tmp_path: Path) -> None:
    xyz, rgb16 = sample(50)
    scanner_file(tmp_path / "near.las", xyz, rgb16)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_las(tmp_path / "near.las")  # 240 m from the origin: 15 micrometre steps, nothing to say
    scanner_file(tmp_path / "utm.las", xyz + [500_000.0, 4_000_000.0, 0.0], rgb16)
    with pytest.warns(UserWarning, match=r"utm\.las: coordinates reach 4,000,2\d\d m .* steps of 25 cm.*"
                      r"map convert utm\.las -o MAP --origin 5001\d\d,40002\d\d,0"):
        coarse = read_las(tmp_path / "utm.las")
    assert np.abs(coarse.xyz[:, 1] - (xyz[:, 1] + 4e6)).max() > 0.01  # what the warning is about
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        shifted = read_map(tmp_path / "utm.las", origin=(500_000.0, 4_000_000.0, 0.0))  # in float64 first
    np.testing.assert_allclose(shifted.xyz, xyz, atol=1e-4)


def test_map_convert_shifts_a_survey_frame_scan_to_the_origin(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rgbd_mcl.cli import main

    xyz, rgb16 = sample(200)
    scanner_file(tmp_path / "utm.laz", xyz + [500_000.0, 4_000_000.0, 0.0], rgb16)
    assert main(["map", "convert", str(tmp_path / "utm.laz"), "-o", str(tmp_path / "m.ply"),
                 "--origin", "500000,4000000,0"]) == 0
    assert "500000 4e+06 0 m subtracted" in capsys.readouterr().out
    np.testing.assert_allclose(read_map(tmp_path / "m.ply").xyz, xyz, atol=1e-4)
    for bad in ("1,2", "nan,0,0", "1e10,0,0", "a,b,c"):
        assert main(["map", "convert", str(tmp_path / "utm.laz"), "-o", str(tmp_path / "n.ply"), "--origin", bad]) == 2
        assert "--origin" in capsys.readouterr().err
