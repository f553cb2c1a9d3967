"""Map files: PLY (via plyfile), PCL's PCD (ascii, binary, binary_compressed), NumPy ``.npz`` and the
scanners' LAS/LAZ (via laspy, the ``las`` extra).

Every reader returns a :class:`ColorPointMap` (xyz float32 metres, colours converted to HSV) and raises
only :class:`MapFormatError`, naming the file and what was expected. Header counts are checked against
the file's size before anything is allocated, so a garbled or hostile header cannot trigger a huge
allocation. Writers go through a temporary file and a rename, so an interrupted write leaves no half map.
PLY parsing is plyfile's, LAS/LAZ laspy's (LAZ through lazrs); PCD parsing is :mod:`rgbd_mcl.map._pcd`
(why not pypcd4: see there).
"""

from __future__ import annotations

import io
import os
import struct
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import plyfile

from rgbd_mcl._files import replacing
from rgbd_mcl._limits import (
    MAX_POSITION_M,
    NPZ_ERRORS,
    LimitError,
    check_inflation,
    check_regular_file,
    memory_budget,
    read_npy,
    read_regular_file,
)
from rgbd_mcl._types import F32, F64, Bool
from rgbd_mcl.errors import MapFormatError, brief
from rgbd_mcl.map import _pcd
from rgbd_mcl.map.point_map import ColorPointMap

PathLike = str | os.PathLike[str]
PcdEncoding = _pcd.PcdEncoding

_GREY = 0.5
#: Bytes of memory reading one point takes at its peak (the decoded row, float64 xyz and rgb, the float32
#: map and its HSV conversion): the budget divided by this bounds the points of a map. Measured: 190 from an
#: .npz of 2e7 points, 204-216 from binary PLYs of 3e5-1e7 (benchmarks/bench_map_scale.py), and a fifth more.
PEAK_BYTES_PER_POINT = 256
#: Float colours up to this are [0, 1] written with rounding; above it they must be clearly 0..255,
#: i.e. at least _BYTE_SHARE of the values above 1.
_UNIT_SLACK = 1.01
_BYTE_SHARE = 0.01
#: Share of a file's points whose coordinates lie beyond MAX_POSITION_M, or whose colour is negative or
#: NaN, that a reader drops (and says so) rather than refusing the file: more is not a map with a few bad
#: rows.
MAX_DROPPED_SHARE = 0.01
_MAX_HEADER = 1 << 20  # bytes; real headers are a few hundred bytes
# plyfile's own (and the PLY spec's) scalar type names, with their sizes in bytes.
_PLY_SIZES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
    "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8,
}  # fmt: skip
_COLOR_NAMES = (("red", "green", "blue"), ("diffuse_red", "diffuse_green", "diffuse_blue"), ("r", "g", "b"))


# ---------------------------------------------------------------------------------------------- dispatch


def read_map(
    path: PathLike, *, allow_no_color: bool = False, drop_non_finite: bool = False, origin: Origin = None
) -> ColorPointMap:
    """Read a map, choosing the format from the suffix: ``.ply``, ``.pcd``, ``.npz``, ``.las`` or ``.laz``.

    ``allow_no_color`` gives colourless files a uniform grey instead of an error; ``drop_non_finite``
    drops NaN/inf points (as organised PCL clouds hold) instead of rejecting the file. ``origin`` (x, y, z)
    metres is subtracted before the coordinates become float32: a scan in its survey frame (UTM) keeps its
    millimetres.
    """
    reader = _reader_for(Path(path))
    try:
        return reader(path, allow_no_color=allow_no_color, drop_non_finite=drop_non_finite, origin=origin)
    except MapFormatError as e:
        if str(e).startswith(str(path)):
            raise
        raise MapFormatError(f"{path}: {e}") from e  # e.g. the map's own "map is empty": name the file


def write_map(path: PathLike, point_map: ColorPointMap) -> None:
    """Write a map in the format its suffix names (binary PLY, binary PCD, ``.npz``, LAS or LAZ)."""
    suffix = Path(path).suffix.lower()
    writers: dict[str, Callable[[PathLike, ColorPointMap], None]] = {
        ".ply": write_ply,
        ".pcd": write_pcd,
        ".npz": write_npz,
        ".las": write_las,
        ".laz": write_las,
    }
    if suffix not in writers:
        raise MapFormatError(f"{path}: unsupported map suffix {suffix!r}; expected {MAP_SUFFIXES}")
    writers[suffix](path, point_map)


MAP_FORMATS = (".ply", ".pcd", ".npz", ".las", ".laz")
MAP_SUFFIXES = ".ply, .pcd, .npz, .las or .laz"


def _reader_for(path: Path) -> Callable[..., ColorPointMap]:
    readers: dict[str, Callable[..., ColorPointMap]] = {
        ".ply": read_ply, ".pcd": read_pcd, ".npz": read_npz, ".las": read_las, ".laz": read_las,
    }
    suffix = path.suffix.lower()
    if suffix not in readers:
        raise MapFormatError(f"{path}: unsupported map suffix {suffix!r}; expected {MAP_SUFFIXES}")
    return readers[suffix]


# ------------------------------------------------------------------------------------------------ shared


def _check_file(path: PathLike) -> Path:
    """A regular map file no larger than the memory budget (a FIFO would block the read)."""
    p = Path(path)
    if p.is_dir():
        raise MapFormatError(f"{p}: no such map file (it is a directory)")
    try:
        check_regular_file(p)
        size = p.stat().st_size
    except FileNotFoundError:
        raise MapFormatError(f"{p}: no such map file") from None
    except (OSError, LimitError) as e:
        raise MapFormatError(f"{p}: map file: {e}") from None
    if size > memory_budget():
        raise MapFormatError(f"{p}: map file of {size:,} bytes; more than the memory budget of "
                             f"{memory_budget():,} bytes (--memory-budget)")
    return p


def _check_points(path: Path, points: int, what: str) -> None:
    """Refuse a map of ``points`` before decoding it, when reading it would exceed the memory budget."""
    need = points * PEAK_BYTES_PER_POINT
    if need > memory_budget():
        raise MapFormatError(
            f"{path}: {what}: {points:,} points, about {need:,} bytes to read; more than the memory "
            f"budget of {memory_budget():,} bytes (--memory-budget)"
        )


def _read_head(path: Path, n: int) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(n)
    except OSError as e:
        raise MapFormatError(f"{path}: cannot read map file: {e}") from e


def _atomic_write(path: PathLike, data: bytes) -> None:
    p = Path(path)
    try:
        with replacing(p) as tmp:
            tmp.write_bytes(data)
    except OSError as e:
        raise MapFormatError(f"{p}: cannot write map file: {e.strerror or e}") from e


def _unit_rgb(path: Path, what: str, channels: list[np.ndarray]) -> F64:
    """Colours (n, 3) in [0, 1] from per-channel arrays, the range decided from the declared type and the
    whole column (never from one value): 8-bit integers /255, 16-bit /65535, wider integers by their
    largest value; floats in [0, 1], or 0..255 when clearly so. Anything else is refused, and a choice
    that is not obvious says so in a warning."""
    rgb = np.stack([np.asarray(c) for c in channels], axis=1)
    if rgb.size == 0:
        return np.zeros(rgb.shape)
    if rgb.dtype.kind in "ui":
        low, high = int(rgb.min()), int(rgb.max())
        if low < 0:
            raise MapFormatError(f"{path}: colour {what} holds negative values ({low}); expected 0..255 or 0..65535")
        if rgb.dtype.itemsize <= 2:
            full = 255.0 if rgb.dtype.itemsize == 1 else 65535.0
        elif high <= 255:
            full = 255.0
        elif high <= 65535:
            full = 65535.0
            warnings.warn(f"{path}: {rgb.dtype} colour {what} up to {high}; read as 0..65535", stacklevel=3)
        else:
            raise MapFormatError(f"{path}: {rgb.dtype} colour {what} holds values up to {high}; expected "
                                 "0..255 or 0..65535 (packed colours belong in one 'rgb' field)")
        return rgb.astype(np.float64) / full
    rgb = rgb.astype(np.float64)
    with np.errstate(invalid="ignore"):
        bad: Bool = ~(rgb >= 0.0).all(axis=1)  # NaN or negative: no colour a writer means
    if bad.sum() > MAX_DROPPED_SHARE * len(rgb):
        raise MapFormatError(f"{path}: {int(bad.sum())} of {len(rgb)} points have a negative or NaN colour "
                             f"{what}; expected values in [0, 1] or 0..255")
    if bad.any():
        warnings.warn(f"{path}: {int(bad.sum())} of {len(rgb)} points have a negative or NaN colour {what}; "
                      "read as 0 there", stacklevel=3)
        rgb = np.where(rgb >= 0.0, rgb, 0.0)
    high = float(rgb.max())
    if high <= 1.0:
        return np.clip(rgb, 0.0, 1.0)
    over = float(np.mean(rgb > 1.0))
    if high <= _UNIT_SLACK:  # [0, 1] with rounding above 1: clip, never divide the whole map by 255
        warnings.warn(f"{path}: float colour {what} in [0, 1] but {over:.2%} of values reach up to {high:.6g}; "
                      "clipped to 1", stacklevel=3)
        return np.clip(rgb, 0.0, 1.0)
    if high <= 255.0 and over >= _BYTE_SHARE:  # some writers store 0..255 as floats
        return np.clip(rgb / 255.0, 0.0, 1.0)
    raise MapFormatError(
        f"{path}: float colour {what} mixes ranges: {over:.2%} of values above 1, up to {high:.6g}; "
        "expected all in [0, 1] or all in 0..255"
    )


def _kept_rows(path: Path, source: np.ndarray, xyz: F32, drop_non_finite: bool) -> Bool:
    """Mask of the usable points of ``xyz`` (float32, cast from ``source`` after the origin's shift),
    dropping with a warning that counts them: NaN or inf coordinates only when asked (organised clouds
    hold them), coordinates beyond MAX_POSITION_M (float32's overflow included) only while they are a small
    share (``MAX_DROPPED_SHARE``) of the file; refused otherwise, with the count."""
    n = len(xyz)
    placeholder: Bool = ~np.isfinite(source).all(axis=1)  # any numeric dtype, no copy
    far: Bool = ~(np.abs(xyz) <= MAX_POSITION_M).all(axis=1) & ~placeholder
    if placeholder.any() and not drop_non_finite:
        raise MapFormatError(
            f"{path}: {int(placeholder.sum())} of {n} points have NaN or inf coordinates; "
            "expected finite xyz (pass drop_non_finite=True to drop them)"
        )
    beyond = f"coordinates beyond {MAX_POSITION_M:.0e} m"
    if far.sum() > MAX_DROPPED_SHARE * n:
        raise MapFormatError(f"{path}: {int(far.sum())} of {n} points have {beyond}; expected metres, within "
                             "reach of any place on Earth (a binary body of another byte order or type?)")
    dropped = placeholder | far
    if dropped.any():
        parts = [f"{int(k.sum())} with {why}" for k, why in ((placeholder, "NaN or inf coordinates"),
                 (far, beyond)) if k.any()]
        warnings.warn(f"{path}: dropped {' and '.join(parts)}; {n - int(dropped.sum())} of {n} points kept",
                      stacklevel=4)
    return ~dropped


def _build_map(
    path: Path, xyz: np.ndarray, rgb: F64 | None, allow_no_color: bool, drop_non_finite: bool, what: str,
    origin: Origin = None,
) -> ColorPointMap:
    with np.errstate(over="ignore", invalid="ignore"):  # out-of-range values become inf, counted below
        xyz32 = _shifted(xyz, origin).astype(np.float32)
    if rgb is None:
        if not allow_no_color:
            raise MapFormatError(
                f"{path}: no colour {what}; expected per-point RGB (pass allow_no_color=True to read "
                "the points with a uniform grey)"
            )
        rgb = np.full(xyz32.shape, _GREY)
    kept = _kept_rows(path, xyz, xyz32, drop_non_finite)
    return _warn_coarse(path, ColorPointMap.from_rgb(xyz32[kept], rgb[kept]))


#: What read_map's ``origin`` takes: (x, y, z) metres, or None (no shift).
Origin = tuple[float, float, float] | None


def _shifted(xyz: np.ndarray, origin: Origin) -> F64:
    """``xyz`` as float64 minus ``origin``, before anything is rounded to float32."""
    xyz64 = np.asarray(xyz, np.float64)
    return xyz64 if origin is None else xyz64 - np.asarray(origin, np.float64)


#: Float32 resolves coordinates to steps of |x| / 2^23: 1 mm up to 8 km from the origin, 3 cm at 500 km
#: (a UTM easting), 25 cm at 4,000 km (a northing). Beyond this step a map is no longer the one written.
COARSEST_STEP_M = 0.001


def _warn_coarse(path: Path, point_map: ColorPointMap) -> ColorPointMap:
    """``point_map``, after saying when its float32 coordinates are coarser than COARSEST_STEP_M: a
    georeferenced scan kept in its survey frame (UTM) loses centimetres to decimetres, silently, unless its
    origin is subtracted first."""
    if len(point_map) == 0:
        return point_map
    lo, hi = point_map.bounds
    far = float(max(np.abs(lo).max(), np.abs(hi).max()))
    step = float(np.spacing(np.float32(far)))
    if step > COARSEST_STEP_M:
        corner = ",".join(f"{v:.0f}" for v in np.floor(lo))
        warnings.warn(f"{path}: coordinates reach {far:,.0f} m from the origin, where float32 keeps steps of "
                      f"{100 * step:.2g} cm; shift the map near the origin when reading it: rgbd-mcl map "
                      f"convert {path.name} -o MAP --origin {corner}", stacklevel=4)
    return point_map


# --------------------------------------------------------------------------------------------------- PLY


def _check_ascii_numbers(path: Path, start: int) -> None:
    """Refuse digit separators in an ascii body ('1_05.3'): NumPy, like Python, reads them as 105.3, but no
    writer puts them in a number, so they are a damaged or hostile file."""
    with path.open("rb") as f:
        f.seek(start)
        while chunk := f.read(1 << 20):
            if b"_" in chunk:
                raise MapFormatError(f"{path}: ascii body holds '_' in a number; expected plain decimal numbers")


def read_ply(
    path: PathLike, *, allow_no_color: bool = False, drop_non_finite: bool = False, origin: Origin = None
) -> ColorPointMap:
    """Read the ``vertex`` element of an ascii or binary PLY (CloudCompare, MeshLab, Open3D, ...).

    Needs properties x, y, z (any numeric type) and colour as red/green/blue (or diffuse_red/... or
    r/g/b): uchar in [0, 255], ushort in [0, 65535] or floats in [0, 1].
    """
    p = _check_file(path)
    _check_ply_sizes(p)
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # overflowing ascii values are caught as inf
            ply = plyfile.PlyData.read(str(p))
    except (plyfile.PlyParseError, ValueError, TypeError, KeyError, IndexError, OverflowError, EOFError) as e:
        raise MapFormatError(f"{p}: not a valid PLY file: {e}") from e
    except OSError as e:
        raise MapFormatError(f"{p}: cannot read PLY file: {e}") from e
    names = [el.name for el in ply.elements]
    if "vertex" not in names:
        raise MapFormatError(f"{p}: no 'vertex' element; expected one, found elements {names}")
    data = ply["vertex"].data
    props = list(data.dtype.names or ())

    def column(name: str) -> np.ndarray:
        col = data[name]
        if col.dtype.kind not in "uif":
            raise MapFormatError(f"{p}: vertex property {name!r} is a list; expected a numeric scalar")
        return np.array(col)  # copy, so the memory map of the file can close

    missing = [a for a in "xyz" if a not in props]
    if missing:
        raise MapFormatError(f"{p}: vertex element lacks {missing}; expected x, y, z, found {props}")
    xyz = np.stack([column(a) for a in "xyz"], axis=1)
    rgb = None
    for triple in _COLOR_NAMES:
        if all(c in props for c in triple):
            rgb = _unit_rgb(p, f"properties {triple}", [column(c) for c in triple])
            break
    return _build_map(p, xyz, rgb, allow_no_color, drop_non_finite, f"properties (found {props})", origin)


def _check_ply_sizes(path: Path) -> None:
    """Reject headers whose element counts need more bytes than the file has, before plyfile allocates.

    This reads only counts and property types; plyfile still parses and validates the header itself.
    """
    head = _read_head(path, _MAX_HEADER)
    if not head.startswith(b"ply"):
        raise MapFormatError(f"{path}: not a PLY file; expected it to start with 'ply'")
    end = head.find(b"end_header")
    newline = head.find(b"\n", end)
    if end < 0 or newline < 0:
        raise MapFormatError(
            f"{path}: PLY header has no 'end_header' line within the first {len(head)} bytes"
        )
    body = path.stat().st_size - (newline + 1)
    try:
        lines = head[:end].decode("ascii").splitlines()
    except UnicodeDecodeError as e:
        raise MapFormatError(f"{path}: PLY header is not ASCII text: {e}") from e
    ascii_body = any(ln.split()[:2] == ["format", "ascii"] for ln in lines)
    if ascii_body:
        _check_ascii_numbers(path, newline + 1)
    needed, count, row, exact = 0, 0, 0, not ascii_body
    rows: dict[str, tuple[int, int]] = {}  # element -> (count, bytes per row)
    name = ""
    for words in (ln.split() for ln in lines):
        if words[:1] == ["element"]:
            needed += count * row
            rows[name] = (count, row)
            name = words[1] if len(words) > 1 else ""
            count, row = (int(words[2]) if len(words) == 3 and words[2].isdigit() else 0), 0
        elif words[:1] == ["property"] and len(words) >= 3:
            # Minimum bytes a row spends on this property: "0 " in ascii, an empty list's length in binary.
            exact = exact and words[1] != "list"
            type_name = words[2] if words[1] == "list" else words[1]
            row += 2 if ascii_body else _PLY_SIZES.get(type_name, 1)
    needed += count * row
    rows[name] = (count, row)
    if needed > body:
        raise MapFormatError(
            f"{path}: PLY header declares elements needing at least {needed} bytes, but only {body} bytes "
            "follow the header (truncated file or garbled counts)"
        )
    vertices, vertex_row = rows.get("vertex", (0, 0))
    _check_points(path, vertices, "the PLY header declares its vertices")
    # Fixed-size binary rows: a body longer than the header declares would be silently cut to the count.
    if exact and vertex_row and body - needed >= vertex_row:
        raise MapFormatError(
            f"{path}: PLY header declares {vertices} vertices ({needed} bytes of binary data) but "
            f"{body} bytes follow the header, {(body - needed) // vertex_row} rows more; expected the "
            "element counts to cover the whole body"
        )


def write_ply(path: PathLike, point_map: ColorPointMap, *, binary: bool = True) -> None:
    """Write x, y, z (float32) and red, green, blue (uchar) vertices; binary little-endian or ascii."""
    vertex = np.empty(len(point_map), [(a, "<f4") for a in "xyz"] + [(c, "u1") for c in _COLOR_NAMES[0]])
    for i, a in enumerate("xyz"):
        vertex[a] = point_map.xyz[:, i]
    rgb = point_map.rgb
    for i, c in enumerate(_COLOR_NAMES[0]):
        vertex[c] = rgb[:, i]
    element = plyfile.PlyElement.describe(vertex, "vertex")
    ply = plyfile.PlyData([element], text=not binary, byte_order="<", comments=["written by rgbd_mcl"])
    buf = io.BytesIO()
    ply.write(buf)
    _atomic_write(path, buf.getvalue())


# --------------------------------------------------------------------------------------------------- PCD


def read_pcd(
    path: PathLike, *, allow_no_color: bool = False, drop_non_finite: bool = False, origin: Origin = None
) -> ColorPointMap:
    """Read a PCL point cloud (ascii, binary or binary_compressed, header v0.5-0.7).

    Needs fields x, y, z and colour as PCL's packed ``rgb`` (float or uint32 bits 0x00RRGGBB) or
    ``rgba`` (uint32, 0xAARRGGBB), or separate r, g, b fields.
    """
    p = _check_file(path)
    try:
        raw = read_regular_file(p)
    except (OSError, LimitError) as e:
        raise MapFormatError(f"{p}: cannot read PCD file: {e}") from e
    names, dtype, columns = _pcd.decode(p, raw, memory_budget() // PEAK_BYTES_PER_POINT)
    missing = [a for a in "xyz" if a not in columns]
    if missing:
        raise MapFormatError(f"{p}: PCD lacks fields {missing}; expected x, y, z, found {names}")
    if any(columns[a].ndim != 1 for a in "xyz"):
        raise MapFormatError(f"{p}: PCD fields x, y, z must have COUNT 1")
    xyz = np.stack([columns[a] for a in "xyz"], axis=1)
    rgb: F64 | None = None
    packed = next((n for n in ("rgb", "rgba") if n in columns), None)
    if packed is not None and columns[packed].ndim == 1 and dtype[packed].itemsize == 4:
        bits = np.ascontiguousarray(columns[packed]).view(np.uint32)
        rgb = np.stack([(bits >> 16) & 255, (bits >> 8) & 255, bits & 255], axis=1) / 255.0
    elif packed is not None and columns[packed].ndim == 2 and columns[packed].shape[1] in (3, 4):
        rgb = _unit_rgb(p, f"field {packed!r}", list(columns[packed][:, :3].T))  # rgb as COUNT 3 (or rgba 4) channels
    elif all(c in columns and columns[c].ndim == 1 for c in "rgb"):
        rgb = _unit_rgb(p, "fields r, g, b", [columns[c] for c in "rgb"])
    return _build_map(p, xyz, rgb, allow_no_color, drop_non_finite, f"fields (found {names})", origin)


def write_pcd(path: PathLike, point_map: ColorPointMap, *, data: PcdEncoding = "binary") -> None:
    """Write fields x y z (float32) and PCL's packed float ``rgb``; ``data`` picks the encoding."""
    _atomic_write(path, _pcd.encode(point_map.xyz, point_map.rgb, data))


# --------------------------------------------------------------------------------------------------- NPZ


def read_npz(
    path: PathLike, *, allow_no_color: bool = False, drop_non_finite: bool = False, origin: Origin = None
) -> ColorPointMap:
    """Read arrays ``xyz`` (n, 3) and ``hsv`` (n, 3) in [0, 1] (or ``rgb`` uint8) as write_npz stores them."""
    p = _check_file(path)
    try:
        arrays = _npz_arrays(p, ("xyz", "hsv", "rgb"), allow_no_color)
    except MapFormatError:
        raise
    except NPZ_ERRORS as e:
        raise MapFormatError(f"{p}: not a valid .npz map: {e}") from e
    if "xyz" not in arrays:
        raise MapFormatError(f"{p}: .npz map lacks array 'xyz'; expected xyz (n, 3) and hsv (n, 3)")
    xyz = arrays["xyz"]
    for key, arr in arrays.items():
        if arr.shape != (len(xyz), 3) or arr.dtype.kind not in "uif":
            raise MapFormatError(f"{p}: .npz array {key!r} has shape {arr.shape} dtype {arr.dtype}; "
                                 f"expected numeric ({len(xyz)}, 3)")  # fmt: skip
    if "hsv" in arrays:
        hsv = arrays["hsv"].astype(np.float32)
        if not (np.isfinite(hsv).all() and (hsv >= 0).all() and (hsv <= 1).all()):
            raise MapFormatError(f"{p}: .npz array 'hsv' holds values outside [0, 1]")
        with np.errstate(over="ignore", invalid="ignore"):
            xyz32 = _shifted(xyz, origin).astype(np.float32)
        kept = _kept_rows(p, xyz, xyz32, drop_non_finite)
        return _warn_coarse(p, ColorPointMap(xyz32[kept], hsv[kept]))
    rgb = _unit_rgb(p, "rgb", list(arrays["rgb"].T)) if "rgb" in arrays else None
    return _build_map(p, xyz, rgb, allow_no_color, drop_non_finite, "array 'hsv' or 'rgb'", origin)


def _npz_arrays(path: Path, keys: tuple[str, ...], allow_no_color: bool) -> dict[str, np.ndarray]:
    """The members ``keys`` of an .npz, each read by read_npy (its declared size checked before any of it
    is inflated) after what a map allows is checked from the archive's directory: a colour array, and
    coordinates that compress as real ones do."""
    arrays: dict[str, np.ndarray] = {}
    with zipfile.ZipFile(path) as zf:
        members = {info.filename.removesuffix(".npy"): info for info in zf.infolist()}
        if not allow_no_color and "xyz" in members and not {"hsv", "rgb"} & set(members):
            # said before the points are inflated, not after
            raise MapFormatError(f"{path}: no colour array 'hsv' or 'rgb'; expected per-point colour (pass "
                                 "allow_no_color=True to read the points with a uniform grey)")
        for key in keys:
            if key not in members:
                continue
            info = members[key]
            if key == "xyz":  # colours may all be alike (a grey map): they are held to xyz's size instead
                try:
                    check_inflation(info, key)
                except LimitError as e:
                    raise MapFormatError(f"{path}: .npz {e}") from e

            def points_in_budget(shape: tuple[int, ...], _dtype: Any, key: str = key) -> None:
                count = int(np.prod(shape, dtype=object))
                if key != "xyz" and "xyz" in arrays and count != arrays["xyz"].size:
                    raise MapFormatError(f"{path}: .npz array {key!r} has shape {shape}; expected "
                                         f"{arrays['xyz'].shape}, as 'xyz'")
                _check_points(path, count // 3, f".npz array {key!r} declares shape {shape}")

            with zf.open(info) as f:  # a LimitError is read_npz's "not a valid .npz map"
                arrays[key] = read_npy(f, key, points_in_budget)
    return arrays


def write_npz(path: PathLike, point_map: ColorPointMap) -> None:
    """Write ``xyz`` and ``hsv`` float32 arrays (lossless for this package's maps)."""
    buf = io.BytesIO()
    np.savez(buf, xyz=point_map.xyz, hsv=point_map.hsv)
    _atomic_write(path, buf.getvalue())


# ----------------------------------------------------------------------------------------------- LAS/LAZ


def _laspy() -> Any:
    try:
        import laspy
    except ImportError:
        raise MapFormatError("LAS/LAZ maps need laspy: pip install 'rgbd-mcl[las]'") from None
    return laspy


def _las_errors(laspy: Any) -> tuple[type[BaseException], ...]:
    """What laspy and its LAZ backend raise on a damaged file (found by the fuzz tests of tests/map/test_las.py)."""
    errors: list[type[BaseException]] = [laspy.errors.LaspyException, ValueError, TypeError, KeyError,
                                         IndexError, OverflowError, EOFError, struct.error, MemoryError]
    try:
        import lazrs

        errors.append(lazrs.LazrsError)
    except ImportError:
        pass
    return tuple(errors)


def read_las(
    path: PathLike, *, allow_no_color: bool = False, drop_non_finite: bool = False, origin: Origin = None
) -> ColorPointMap:
    """Read an ASPRS LAS or LAZ point cloud (scanners, CloudCompare, PDAL), versions 1.0-1.4.

    Colour comes from the point formats that carry it (2, 3, 5, 7, 8, 10) as 16-bit red, green, blue;
    files whose colours all fit in 0..255 were written with 8-bit values (a common writer's habit, which
    CloudCompare also detects) and are read as such, with a warning. Before any point is decoded, the
    header's sizes are checked against the file (LAS) and the memory budget (LAS and LAZ), and so is the
    LAZ chunk size, which the decoder allocates at once.
    """
    p = _check_file(path)
    laspy = _laspy()
    _check_las_layout(p)
    try:
        with open(p, "rb") as f, laspy.open(f, laz_backend=laspy.LazBackend.Lazrs) as reader:
            header = reader.header
            count = int(header.point_count)
            _check_points(p, count, "header point count")
            if header.are_points_compressed:
                _check_laz_chunks(p, header)
            else:
                need = int(header.offset_to_point_data) + count * int(header.point_format.size)
                if need > p.stat().st_size:
                    raise MapFormatError(f"{p}: LAS header declares {count:,} points ({need:,} bytes) but the "
                                         f"file has {p.stat().st_size:,} bytes")
            names = list(header.point_format.dimension_names)
            data = reader.read()
            xyz = np.stack([np.asarray(data.x), np.asarray(data.y), np.asarray(data.z)], axis=1)
            channels = [np.asarray(data[c]) for c in ("red", "green", "blue")] if "red" in names else None
    except MapFormatError:
        raise
    except OSError as e:
        raise MapFormatError(f"{p}: cannot read LAS/LAZ file: {e}") from e
    except BaseException as e:  # lazrs's Rust panics arrive as pyo3's PanicException, a BaseException
        if not isinstance(e, _las_errors(laspy)) and type(e).__name__ != "PanicException":
            raise
        raise MapFormatError(f"{p}: not a valid LAS/LAZ file: {brief(e)}") from e
    if len(xyz) != count:
        raise MapFormatError(f"{p}: LAS header declares {count:,} points but {len(xyz):,} were decoded")
    rgb = None
    if channels is not None:
        high = max(int(c.max()) for c in channels) if count else 0
        if 0 < high <= 255:
            warnings.warn(f"{p}: 16-bit LAS colours all within 0..255; read as 8-bit values", stacklevel=2)
            rgb = np.stack(channels, axis=1).astype(np.float64) / 255.0
        else:
            rgb = _unit_rgb(p, "red, green, blue", channels)
    return _build_map(p, xyz, rgb, allow_no_color, drop_non_finite,
                      f"dimensions (point format {header.point_format.id}: {names})", origin)


#: Bytes of a LAS 1.0-1.4 public header block before its VLRs, and of one VLR's own header.
_LAS_MIN_HEADER, _VLR_HEADER = 227, 54


def _check_las_layout(path: Path) -> None:
    """The public header's offset to the points and its VLR count within the file, read from their fixed
    places (ASPRS LAS 1.4, table 3) before laspy reserves memory for what they claim."""
    head = _read_head(path, _LAS_MIN_HEADER)
    if len(head) < _LAS_MIN_HEADER or not head.startswith(b"LASF"):
        raise MapFormatError(f"{path}: not a LAS/LAZ file; expected a {_LAS_MIN_HEADER}-byte header starting "
                             "with 'LASF'")
    header_size, offset, vlrs = struct.unpack_from("<HII", head, 94)
    size = path.stat().st_size
    if not _LAS_MIN_HEADER <= header_size <= offset <= size or vlrs * _VLR_HEADER > offset - header_size:
        raise MapFormatError(f"{path}: LAS header's layout (header {header_size} bytes, {vlrs:,} VLRs, points at "
                             f"byte {offset:,}) does not fit the file's {size:,} bytes")


def _check_laz_chunks(path: Path, header: Any) -> None:
    """The LAZ chunk (points decoded at once) within the memory budget: lazrs reserves it whole."""
    import lazrs

    vlr = next((v for v in header.vlrs if type(v).__name__ == "LasZipVlr"), None)
    if vlr is None:
        raise MapFormatError(f"{path}: compressed LAS without its 'laszip encoded' VLR")
    laz = lazrs.LazVlr(vlr.record_data)
    if laz.item_size() != header.point_format.size:
        raise MapFormatError(f"{path}: LAZ items of {laz.item_size()} bytes for point format "
                             f"{header.point_format.id} of {header.point_format.size} bytes")
    variable, count = laz.uses_variable_size_chunks(), int(header.point_count)
    if not variable and laz.chunk_size() * laz.item_size() * 4 > memory_budget():
        raise MapFormatError(f"{path}: LAZ chunks of {laz.chunk_size():,} points; more than the memory budget "
                             f"of {memory_budget():,} bytes allows (--memory-budget)")
    # the chunk table (LAZ 1.4: its offset is the first 8 bytes of the point data, or -1 when absent) has
    # at most one entry per chunk, and lazrs reserves its declared length at once
    with open(path, "rb") as f:
        f.seek(int(header.offset_to_point_data))
        (table,) = struct.unpack("<q", f.read(8).ljust(8, b"\xff"))
        if table == -1:
            return
        f.seek(max(table, 0))
        head = f.read(8)
    most = max(count, 1) if variable else -(-count // max(laz.chunk_size(), 1)) + 1
    if not 0 <= table <= path.stat().st_size - 8 or len(head) < 8 or struct.unpack("<II", head)[1] > most:
        raise MapFormatError(f"{path}: LAZ chunk table (at byte {table:,}) is outside the file or lists more "
                             f"chunks than {count:,} points fill")


def write_las(path: PathLike, point_map: ColorPointMap) -> None:
    """Write LAS 1.2 point format 2 (x, y, z at 0.1 mm, 16-bit RGB); ``.laz`` compresses it with lazrs."""
    laspy = _laspy()
    p = Path(path)
    header = laspy.LasHeader(point_format=2, version="1.2")
    lo = point_map.bounds[0].astype(np.float64) if len(point_map) else np.zeros(3)
    header.offsets = np.floor(lo)
    header.scales = np.full(3, 1e-4)
    las = laspy.LasData(header)
    xyz = point_map.xyz.astype(np.float64)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rgb16 = point_map.rgb.astype(np.uint16) * 257  # 0..255 -> 0..65535
    las.red, las.green, las.blue = rgb16[:, 0], rgb16[:, 1], rgb16[:, 2]
    try:
        with replacing(p) as tmp:  # ends in p's suffix: laspy picks LAZ compression from it
            las.write(str(tmp))
    except (OSError, *_las_errors(laspy)) as e:
        raise MapFormatError(f"{p}: cannot write LAS/LAZ file: {brief(e)}") from e
