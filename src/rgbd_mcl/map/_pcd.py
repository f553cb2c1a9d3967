"""PCL's PCD format, ascii, binary and binary_compressed (LZF), for :mod:`rgbd_mcl.map.io`.

Private: io.py owns file access and colour handling; this module turns file bytes into named columns
and back. All multi-byte values are little-endian, as PCL writes them on every platform it runs on.

Why not the ``pypcd4`` package: it pulls in pydantic (with its compiled core) and a C LZF extension for
a few hundred lines of parsing, lets ValueError/RuntimeError/UnicodeDecodeError escape on bad files,
allocates whatever the header declares, splits ascii rows on single spaces only, and writes the packed
``rgb`` float in ascii with ten decimals (every colour becomes 0). LZF is pure Python here: 1-10 MB/s
depending on the data, enough for maps of a few million points, which are read once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from rgbd_mcl._types import F32, U8
from rgbd_mcl.errors import MapFormatError

PcdEncoding = Literal["ascii", "binary", "binary_compressed"]

_MAX_HEADER = 1 << 20  # bytes; real headers are a few hundred bytes
_PCD_TYPES = {
    ("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8",
    ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
}  # fmt: skip
# An LZF back-reference token of 3 bytes expands to at most 264 bytes.
_LZF_MAX_RATIO = 88
#: Largest binary_compressed body decoded: at 1-10 MB/s more would be a hang, not a read.
_LZF_MAX_RAW = 128 << 20
#: Values per field: PCL's largest descriptors (FPFH 33, SHOT 352) stay far below this.
_MAX_COUNT = 4096


class _PcdHeader(NamedTuple):
    names: list[str]  # field names without PCL's "_" padding
    dtype: np.dtype[np.void]  # one point, padding included, little-endian
    points: int
    encoding: str


def _parse_header(path: Path, raw: bytes, max_points: int) -> tuple[_PcdHeader, bytes]:
    """The header's fields and the bytes after the DATA line; counts are checked against the file size."""
    fields: dict[str, list[str]] = {}
    pos = 0
    while True:
        newline = raw.find(b"\n", pos, _MAX_HEADER)
        if newline < 0:
            raise MapFormatError(f"{path}: PCD header has no DATA line; expected VERSION, FIELDS, ..., DATA")
        try:
            line = raw[pos:newline].decode("ascii").strip()
        except UnicodeDecodeError as e:
            raise MapFormatError(f"{path}: PCD header is not ASCII text: {e}") from e
        pos = newline + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        key = key.upper()
        if key in fields:
            raise MapFormatError(f"{path}: PCD header repeats {key}")
        fields[key] = values
        if key == "DATA":
            break
    for key in ("FIELDS", "SIZE", "TYPE"):
        if key not in fields:
            raise MapFormatError(f"{path}: PCD header lacks {key}; expected FIELDS, SIZE, TYPE before DATA")
    names = fields["FIELDS"]
    counts_s = fields.get("COUNT", ["1"] * len(names))
    if not (len(names) == len(fields["SIZE"]) == len(fields["TYPE"]) == len(counts_s)) or not names:
        raise MapFormatError(
            f"{path}: PCD header has {len(names)} FIELDS but {len(fields['SIZE'])} SIZE, "
            f"{len(fields['TYPE'])} TYPE and {len(counts_s)} COUNT entries; expected one each per field"
        )
    try:
        sizes, counts = [int(s) for s in fields["SIZE"]], [int(c) for c in counts_s]
        width = int(fields.get("WIDTH", ["-1"])[0])
        height = int(fields.get("HEIGHT", ["1"])[0])
        points = int(fields["POINTS"][0]) if "POINTS" in fields else width * height
    except (ValueError, IndexError) as e:
        raise MapFormatError(
            f"{path}: PCD header has a non-integer SIZE/COUNT/WIDTH/HEIGHT/POINTS: {e}"
        ) from e
    if points > max_points or max(counts) > _MAX_COUNT:
        raise MapFormatError(
            f"{path}: PCD header declares {points} points with COUNT up to {max(counts)}; expected at most "
            f"{max_points:,} points (the memory budget, --memory-budget) and COUNT <= {_MAX_COUNT}"
        )
    if points < 0 or min(counts) < 1 or (width >= 0 and width * height != points):
        raise MapFormatError(
            f"{path}: PCD header declares POINTS {points}, WIDTH {width}, HEIGHT {height}, COUNT {counts}; "
            "expected POINTS = WIDTH * HEIGHT >= 0 and counts >= 1"
        )
    unique: list[str] = []
    formats: list[tuple[str, str, tuple[int, ...]]] = []
    for i, (name, type_, size, count) in enumerate(zip(names, fields["TYPE"], sizes, counts, strict=True)):
        if (type_.upper(), size) not in _PCD_TYPES:
            raise MapFormatError(
                f"{path}: PCD field {name!r} has TYPE {type_} SIZE {size}; expected F4/F8, U1-U8 or I1-I8"
            )
        # PCL pads with fields named "_"; keep their bytes but give them unique names.
        key = f"_pad{i}" if name == "_" else name
        if key in unique:
            raise MapFormatError(f"{path}: PCD field {name!r} appears twice in FIELDS")
        unique.append(key)
        formats.append((key, _PCD_TYPES[(type_.upper(), size)], (count,) if count > 1 else ()))
    encoding = fields["DATA"][0].lower() if fields["DATA"] else ""
    if encoding not in ("ascii", "binary", "binary_compressed"):
        raise MapFormatError(f"{path}: PCD DATA {encoding!r}; expected ascii, binary or binary_compressed")
    dtype = np.dtype(formats)
    body = raw[pos:]
    # Even ascii needs two bytes per value ("0 "), so this bounds every allocation by the file size.
    min_bytes = points * (2 * sum(counts) if encoding == "ascii" else dtype.itemsize)
    if encoding != "binary_compressed" and min_bytes > len(body):
        raise MapFormatError(
            f"{path}: PCD header declares {points} points (at least {min_bytes} bytes of {encoding} data) "
            f"but only {len(body)} bytes follow the header (truncated file or garbled POINTS)"
        )
    named = [n for n in unique if not n.startswith("_pad")]
    return _PcdHeader(named, dtype, points, encoding), body


def _ascii_columns(
    path: Path, body: bytes, names: list[str], dtype: np.dtype[np.void], points: int
) -> dict[str, np.ndarray]:
    if b"_" in body:  # NumPy reads '1_05.3' as 105.3; no writer puts digit separators in a number
        raise MapFormatError(f"{path}: PCD ascii body holds '_' in a number; expected plain decimal numbers")
    tokens = body.split()
    width = sum(int(np.prod(dtype[n].shape)) for n in dtype.names or ())
    if len(tokens) != points * width:
        raise MapFormatError(
            f"{path}: PCD ascii body holds {len(tokens)} values; expected {points} points x {width} values"
            + (" (truncated file?)" if len(tokens) < points * width else "")
        )
    table = np.array(tokens, dtype=bytes).reshape(points, width) if points else np.zeros((0, width), "S1")
    columns: dict[str, np.ndarray] = {}
    col = 0
    for name in dtype.names or ():
        count = int(np.prod(dtype[name].shape))
        cells = table[:, col : col + count] if count > 1 else table[:, col]
        col += count
        if name not in names:
            continue
        base = dtype[name].base
        try:
            if name in ("rgb", "rgba"):
                columns[name] = _ascii_packed_rgb(cells)
            elif base.kind == "f":
                columns[name] = cells.astype(np.float64)
            else:
                columns[name] = cells.astype(np.int64)
        except (ValueError, OverflowError) as e:
            raise MapFormatError(f"{path}: PCD ascii field {name!r} holds a non-numeric value; expected "
                                 f"numbers of its type ({dtype[name].base})") from e
    return columns


def _ascii_packed_rgb(cells: np.ndarray) -> np.ndarray:
    """Packed colour bits (uint32) from ascii cells.

    PCL writes the float ``rgb`` field as its uint32 bit pattern in ascii (several opaque colours are NaN
    as floats), older writers print the float itself; integers are taken as bits, anything else as float.
    """
    try:
        ints = cells.astype(np.int64)
        if ints.size == 0 or (ints.min() >= 0 and ints.max() < 2**32):
            return ints.astype(np.uint32)
    except (ValueError, OverflowError):
        pass
    with np.errstate(over="ignore", invalid="ignore"):
        return cells.astype(np.float32).view(np.uint32)


def _compressed_columns(
    path: Path, body: bytes, names: list[str], dtype: np.dtype[np.void], points: int
) -> dict[str, np.ndarray]:
    if len(body) < 8:
        raise MapFormatError(f"{path}: truncated binary_compressed PCD; expected 8 bytes of sizes")
    compressed_size, raw_size = (int(v) for v in np.frombuffer(body, "<u4", count=2))
    expected = points * dtype.itemsize
    if raw_size != expected:
        raise MapFormatError(
            f"{path}: binary_compressed PCD declares {raw_size} uncompressed bytes; expected {expected} "
            f"({points} points of {dtype.itemsize} bytes)"
        )
    if raw_size > _LZF_MAX_RAW:
        raise MapFormatError(
            f"{path}: binary_compressed PCD of {raw_size:,} uncompressed bytes; this pure-Python LZF reads "
            f"at most {_LZF_MAX_RAW:,} (convert it to binary PCD, e.g. pcl_convert_pcd_ascii_binary)"
        )
    if compressed_size > len(body) - 8 or raw_size > _LZF_MAX_RATIO * compressed_size + 64:
        raise MapFormatError(
            f"{path}: binary_compressed PCD declares {compressed_size} compressed bytes for {raw_size} "
            f"uncompressed, with {len(body) - 8} bytes in the file (truncated or garbled)"
        )
    try:
        raw = lzf_decompress(body[8 : 8 + compressed_size], raw_size) if raw_size else b""
    except ValueError as e:
        raise MapFormatError(f"{path}: corrupt LZF data in binary_compressed PCD: {e}") from e
    # The uncompressed block stores each field for all points in turn (structure of arrays).
    columns: dict[str, np.ndarray] = {}
    offset = 0
    for name in dtype.names or ():
        field = dtype[name]
        n_bytes = points * field.itemsize
        if name in names:
            flat = np.frombuffer(raw, field.base, count=points * int(np.prod(field.shape)), offset=offset)
            columns[name] = flat.reshape((points, *field.shape))
        offset += n_bytes
    return columns


def decode(
    path: Path, raw: bytes, max_points: int = 2**40
) -> tuple[list[str], np.dtype[np.void], dict[str, np.ndarray]]:
    """Field names (padding dropped), the point dtype and one array per field, (n,) or (n, count);
    a header declaring more than ``max_points`` is refused before anything is allocated."""
    (names, dtype, points, encoding), body = _parse_header(path, raw, max_points)
    if encoding == "ascii":
        return names, dtype, _ascii_columns(path, body, names, dtype, points)
    if encoding == "binary":
        if len(body) < points * dtype.itemsize:
            raise MapFormatError(
                f"{path}: truncated PCD body; expected {points} points of {dtype.itemsize} bytes "
                f"({points * dtype.itemsize} bytes), found {len(body)}"
            )
        rows = np.frombuffer(body, dtype, count=points)
        return names, dtype, {n: rows[n] for n in names}
    return names, dtype, _compressed_columns(path, body, names, dtype, points)


def encode(xyz: F32, rgb: U8, data: PcdEncoding) -> bytes:
    """A whole file with fields x y z (float32) and PCL's packed float ``rgb``, as PointXYZRGB is saved."""
    n = len(xyz)
    rgb32 = rgb.astype(np.uint32)
    bits = (rgb32[:, 0] << 16) | (rgb32[:, 1] << 8) | rgb32[:, 2]
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\n"
        f"TYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    ).encode("ascii")
    xyz = np.asarray(xyz, "<f4")
    if data == "ascii":
        # 9 significant digits round-trip float32; rgb as its uint32 bits, as PCL writes it.
        rows = zip(xyz.tolist(), bits.tolist(), strict=True)
        payload = "".join(f"{x:.9g} {y:.9g} {z:.9g} {c}\n" for (x, y, z), c in rows).encode("ascii")
    elif data == "binary":
        table = np.empty(n, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
        table["x"], table["y"], table["z"], table["rgb"] = xyz[:, 0], xyz[:, 1], xyz[:, 2], bits
        payload = table.tobytes()
    elif data == "binary_compressed":
        columns = [np.ascontiguousarray(xyz[:, i]) for i in range(3)] + [bits.astype("<u4")]
        soa = b"".join(c.tobytes() for c in columns)
        packed = lzf_compress(soa)
        payload = np.array([len(packed), len(soa)], "<u4").tobytes() + packed
    else:
        raise MapFormatError(f"PCD data {data!r}: expected ascii, binary or binary_compressed")
    return header + payload


# --------------------------------------------------------------------------------------------------- LZF


def lzf_decompress(data: bytes, size: int) -> bytes:
    """Decompress an LZF stream (liblzf's format) that must expand to exactly ``size`` bytes.

    Raises ValueError on a truncated stream, a reference before the start or a wrong output size.
    """
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            run = ctrl + 1
            if i + run > n:
                raise ValueError(f"literal run of {run} bytes at input byte {i - 1} overruns the stream")
            out += data[i : i + run]
            i += run
        else:  # back reference: length in the top 3 bits (7 means one more length byte), 13-bit offset
            length = ctrl >> 5
            if length == 7:
                if i >= n:
                    raise ValueError("stream ends inside a back reference")
                length += data[i]
                i += 1
            if i >= n:
                raise ValueError("stream ends inside a back reference")
            ref = len(out) - ((ctrl & 31) << 8) - data[i] - 1
            i += 1
            length += 2
            if ref < 0:
                raise ValueError(f"back reference to {ref} before the start of the output")
            distance = len(out) - ref
            if distance >= length:
                out += out[ref : ref + length]
            else:  # overlapping copy repeats the last `distance` bytes
                out += (out[ref:] * (length // distance + 1))[:length]
        if len(out) > size:
            raise ValueError(f"stream expands past the expected {size} bytes")
    if len(out) != size:
        raise ValueError(f"stream expands to {len(out)} bytes; expected {size}")
    return bytes(out)


def lzf_compress(data: bytes) -> bytes:
    """Compress to an LZF stream that liblzf (and PCL) can read; greedy, one hash slot per 3-byte key."""
    out = bytearray()
    last: dict[bytes, int] = {}
    n, i, lit_start = len(data), 0, 0

    def flush_literals(end: int) -> None:
        for s in range(lit_start, end, 32):
            chunk = data[s : min(s + 32, end)]
            out.append(len(chunk) - 1)
            out.extend(chunk)

    while i < n - 2:
        key = data[i : i + 3]
        ref = last.get(key)
        last[key] = i
        if ref is None or i - ref - 1 > 0x1FFF:
            i += 1
            continue
        max_len = min(264, n - i)
        length = 3
        while length < max_len and data[ref + length] == data[i + length]:
            length += 1
        flush_literals(i)
        off, code = i - ref - 1, length - 2
        if code < 7:
            out += bytes(((code << 5) | (off >> 8), off & 255))
        else:
            out += bytes(((7 << 5) | (off >> 8), code - 7, off & 255))
        i += length
        lit_start = i
    flush_literals(n)
    return bytes(out)
