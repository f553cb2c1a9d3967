"""The TUM RGB-D layout: ``rgb.txt``, ``depth.txt``, optional ``associations.txt``, ``groundtruth.txt``.

A sequence folder holds index files of ``timestamp path`` lines (``#`` comments), the PNGs they name and,
optionally, a TUM trajectory of the camera (T_world_camera). Colour frames are paired with depth frames
by ``associations.txt`` (``t_rgb rgb_path t_depth depth_path``, as TUM's associate.py writes it) when
present, else by nearest timestamp within ``max_dt``. A frame's timestamp is its colour image's.

Depth PNGs are 16-bit, ``depth_m = value / depth_scale``: TUM writes 5000 per metre, many other tools
(SUN3D, RealSense, Azure Kinect) millimetres, 1000. Intrinsics come from a file (a 3x3 matrix, or one line
``fx fy cx cy [width height]``), a named preset, or an :class:`Intrinsics` value. Frames are read only when
iterated. The camera is the base (T_base_camera = identity) unless another mount is given.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from PIL import Image

from rgbd_mcl._limits import DEPTH_SCALE_RANGE, LimitError, check_regular_file, is_depth_scale, memory_budget
from rgbd_mcl._types import F32, F64, U8
from rgbd_mcl._validate import decimal
from rgbd_mcl.camera import PLAUSIBLE_MEDIAN_DEPTH, XTION, Intrinsics, RGBDFrame, check_intrinsics
from rgbd_mcl.datasets.base import checked_mount, warn_unpaired
from rgbd_mcl.errors import DatasetError
from rgbd_mcl.evaluation import associate
from rgbd_mcl.geometry import invert
from rgbd_mcl.trajectory import POSE_TOLERANCE_S, read_text, read_tum

PathLike = str | os.PathLike[str]

TUM_DEPTH_SCALE = 5000.0
MILLIMETRE_DEPTH_SCALE = 1000.0
#: File names searched for intrinsics, in the sequence folder and then its parent.
INTRINSICS_FILES = ("camera-intrinsics.txt", "intrinsics.txt", "camera.txt")
#: Named intrinsics: TUM's published calibrations (cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats).
INTRINSICS_PRESETS: dict[str, Intrinsics] = {
    "tum-default": Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480),
    "tum-fr1": Intrinsics(517.3, 516.5, 318.6, 255.3, 640, 480),
    "tum-fr2": Intrinsics(520.9, 521.0, 325.1, 249.7, 640, 480),
    "tum-fr3": Intrinsics(535.4, 539.2, 320.1, 247.6, 640, 480),
    "xtion": XTION,
}


class DepthScaleWarning(UserWarning):
    """The depths of a frame look like the wrong unit (median far outside a room's range)."""


# ------------------------------------------------------------------------------------------- index files


def read_index(path: PathLike, columns: int = 2) -> list[list[str]]:
    """Rows of a TUM index file (``timestamp path`` pairs, ``columns`` words per line, ``#`` comments).

    Timestamps (every even column) must be finite and strictly increasing (in the first column);
    errors name the file and line.
    """
    p = Path(path)
    rows: list[list[str]] = []
    previous = -math.inf
    for number, line in enumerate(read_text(p, "index file").splitlines(), start=1):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        if len(words) != columns:
            expected = "timestamp path" if columns == 2 else "t_rgb rgb_path t_depth depth_path"
            raise DatasetError(f"{p}:{number}: {len(words)} columns; expected {columns} ({expected})")
        for word in words[::2]:
            try:
                t = decimal(word)
            except ValueError as e:
                raise DatasetError(f"{p}:{number}: timestamp {word!r} is not a number") from e
            if not math.isfinite(t):
                raise DatasetError(f"{p}:{number}: timestamp {word!r} is not finite")
        t = float(words[0])
        if not t > previous:
            raise DatasetError(
                f"{p}:{number}: timestamp {words[0]} is not after the previous {previous!r}; expected "
                "timestamps in increasing order"
            )
        previous = t
        rows.append(words)
    if not rows:
        raise DatasetError(f"{p}: index file lists no frames")
    return rows


# --------------------------------------------------------------------------------------------- intrinsics


def read_intrinsics(path: PathLike, width: int | None = None, height: int | None = None) -> Intrinsics:
    """Intrinsics from a text file: a 3x3 camera matrix (3 rows of 3 numbers), or one line
    ``fx fy cx cy [width height]``. ``width``/``height`` fill in a size the file does not give."""
    p = Path(path)
    numbers: list[list[float]] = []
    for number, line in enumerate(read_text(p, "intrinsics file").splitlines(), start=1):
        words = line.replace(",", " ").split()
        if not words or words[0].startswith("#"):
            continue
        try:
            numbers.append([decimal(w) for w in words])
        except ValueError as e:
            raise DatasetError(f"{p}:{number}: non-numeric value in intrinsics ({e})") from e
    shape = [len(row) for row in numbers]
    if shape == [3, 3, 3]:
        K = np.array(numbers)
        if not (np.allclose(K[2], (0.0, 0.0, 1.0)) and K[1, 0] == 0.0 and K[0, 1] == 0.0):
            raise DatasetError(
                f"{p}: expected a pinhole matrix [[fx 0 cx] [0 fy cy] [0 0 1]], got {K.tolist()}"
            )
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    elif len(shape) == 1 and shape[0] in (4, 6):
        fx, fy, cx, cy = numbers[0][:4]
        if shape[0] == 6:
            width, height = _whole(p, numbers[0][4]), _whole(p, numbers[0][5])
    else:
        raise DatasetError(
            f"{p}: unrecognised intrinsics layout (rows of {shape} numbers); expected a 3x3 matrix or one "
            "line 'fx fy cx cy [width height]'"
        )
    if width is None or height is None:
        raise DatasetError(f"{p}: the file gives no image size; pass width and height")
    return check_intrinsics(
        Intrinsics(float(fx), float(fy), float(cx), float(cy), int(width), int(height)), str(p)
    )


def _whole(path: Path, value: float) -> int:
    if not (math.isfinite(value) and value == int(value) and value >= 1):
        raise DatasetError(f"{path}: image size {value} is not a positive whole number of pixels")
    return int(value)


# ------------------------------------------------------------------------------------------------- images


#: Largest image read: an 8K frame is 33 Mpx; a header beyond this is a decompression bomb, not a camera.
MAX_IMAGE_PIXELS = 40_000_000


def _open_png(path: Path) -> Image.Image:
    """The image at ``path``, decoded, its size checked from the header first; the caller closes it."""
    try:
        check_regular_file(path)  # before open: a FIFO would block it
        image = Image.open(path)
        try:
            _check_image_size(path, image)
            image.load()  # decode now, so a truncated file fails here, naming itself
        except BaseException:
            image.close()
            raise
    except LimitError as e:
        raise DatasetError(f"{path}: image file: {e}") from e
    except FileNotFoundError as e:
        raise DatasetError(f"{path}: no such image file") from e
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as e:
        # A decompression bomb is an image whose header declares far more pixels than a camera makes.
        raise DatasetError(f"{path}: cannot decode image (truncated or not an image?): {e}") from e
    return image


def _check_image_size(path: Path, image: Image.Image) -> None:
    """The header's size, before decoding: a small file may declare a huge image."""
    width, height = image.size
    need = width * height * len(image.getbands()) * 4  # decoded, then converted to float32
    if width * height > MAX_IMAGE_PIXELS:
        raise DatasetError(f"{path}: image is {width}x{height}; expected a camera image of at most "
                           f"{MAX_IMAGE_PIXELS:,} pixels")
    if need > memory_budget():
        raise DatasetError(f"{path}: image is {width}x{height}, {need:,} bytes once decoded; more than "
                           f"the memory budget of {memory_budget():,} bytes (--memory-budget)")


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) from an image's header, without decoding the pixels."""
    try:
        check_regular_file(path)  # a FIFO would block Image.open
        with Image.open(path) as image:
            return int(image.size[0]), int(image.size[1])
    except FileNotFoundError as e:
        raise DatasetError(f"{path}: no such image file") from e
    except LimitError as e:
        raise DatasetError(f"{path}: image file: {e}") from e
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as e:
        raise DatasetError(f"{path}: cannot read image header: {e}") from e


def read_depth_png(path: PathLike, depth_scale: float) -> F32:
    """Depth (h, w) float32 metres from a 16-bit PNG: value / ``depth_scale``; 0 stays 0 (no reading)."""
    p = Path(path)
    with _open_png(p) as image:
        if image.mode not in ("I;16", "I;16B", "I;16L", "I"):
            raise DatasetError(f"{p}: depth image has mode {image.mode!r}; expected a 16-bit single-channel PNG")
        raw = np.asarray(image)
    if raw.ndim != 2:
        raise DatasetError(f"{p}: depth image has shape {raw.shape}; expected one channel")
    return (raw.astype(np.float32) / np.float32(depth_scale)).astype(np.float32)


#: Image modes a colour frame may have: 8 bits a channel (greyscale, palette and alpha are converted). A
#: 16-bit or float image converted to RGB would be clipped at 255 without a word.
COLOR_MODES = ("1", "L", "LA", "P", "PA", "RGB", "RGBA", "RGBX", "CMYK", "YCbCr")


def read_rgb_png(path: PathLike) -> U8:
    """Colour (h, w, 3) uint8 RGB; greyscale, palette and RGBA images are converted."""
    p = Path(path)
    with _open_png(p) as image:
        if image.mode not in COLOR_MODES:
            raise DatasetError(f"{p}: colour image has mode {image.mode!r}; expected 8 bits a channel (RGB, "
                               f"RGBA, greyscale or palette)")
        rgb = image if image.mode == "RGB" else image.convert("RGB")
        return np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8))


def check_depth_scale(depth: F32, what: str, depth_scale: float) -> None:
    """Warn (DepthScaleWarning) when the median valid depth is outside PLAUSIBLE_MEDIAN_DEPTH."""
    valid = depth[depth > 0]
    if valid.size == 0:
        return
    median = float(np.median(valid))
    lo, hi = PLAUSIBLE_MEDIAN_DEPTH
    if not lo <= median <= hi:
        suggestion = depth_scale * median / 2.0  # the scale that would put the median near 2 m
        warnings.warn(
            f"{what}: median depth {median:.3g} m with depth_scale {depth_scale:g} looks wrong; TUM uses 5000 "
            f"per metre, millimetre PNGs 1000 (a scale near {suggestion:.3g} would give 2 m)",
            DepthScaleWarning,
            stacklevel=3,
        )


# ------------------------------------------------------------------------------------------------ dataset


#: The recording's own odometry (T_odom_base, TUM format), read when no other file is given.
ODOMETRY_FILE = "odometry.txt"


class TumRgbd:
    """A TUM RGB-D sequence folder as a :class:`~rgbd_mcl.datasets.base.Dataset`.

    ``intrinsics``: an Intrinsics, a preset name (INTRINSICS_PRESETS), a file path, or None to look for
    INTRINSICS_FILES in the folder and its parent. ``groundtruth``: a TUM file of T_world_camera, None
    for ``groundtruth.txt`` if present, or False for none; ``odometry`` likewise (T_odom_base, default the
    folder's ``odometry.txt``); poses are read at the frames' stamps by rgbd_mcl.trajectory.poses_at,
    ``gt_max_dt`` seconds its tolerance beyond a file's ends. ``T_base_camera`` (4, 4) mounts the camera on a base (default: identity).
    ``groundtruth_frame``: "camera" (TUM's convention) or "base", the frame the ground-truth file holds.
    """

    def __init__(
        self,
        root: PathLike,
        *,
        depth_scale: float = TUM_DEPTH_SCALE,
        intrinsics: Intrinsics | str | PathLike | None = None,
        groundtruth: PathLike | bool | None = None,
        odometry: PathLike | bool | None = None,
        max_dt: float = 0.02,
        gt_max_dt: float = POSE_TOLERANCE_S,
        T_base_camera: F64 | None = None,
        groundtruth_frame: str = "camera",
    ) -> None:
        self.root = Path(root)
        if groundtruth_frame not in ("camera", "base"):
            raise DatasetError(f"groundtruth_frame: expected 'camera' or 'base', got {groundtruth_frame!r}")
        #: What the ground-truth file holds: T_world_camera (TUM's convention) or T_world_base.
        self.groundtruth_frame = groundtruth_frame
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: no such TUM sequence folder")
        if not is_depth_scale(depth_scale):
            raise DatasetError(f"depth_scale: expected {DEPTH_SCALE_RANGE}, got {depth_scale}")
        self.name = self.root.name
        self.depth_scale = float(depth_scale)
        self.max_dt = float(max_dt)
        self._timestamps, self._rgb_paths, self._depth_paths = self._pairs()
        self.intrinsics: Intrinsics = self._intrinsics(intrinsics)
        self.T_base_camera: F64 = np.eye(4) if T_base_camera is None else checked_mount(T_base_camera)
        self._groundtruth = self._poses_at_frames(
            self._groundtruth_path(groundtruth), gt_max_dt, "ground truth"
        )
        if odometry is None and (self.root / ODOMETRY_FILE).is_file():
            odometry = self.root / ODOMETRY_FILE  # the recording's own, as `sim export` writes it
        self._odometry = (
            None if odometry is None or odometry is False
            else self._poses_at_frames(Path(odometry), gt_max_dt, "odometry")
        )
        if self._odometry is not None and np.isnan(self._odometry).any():
            raise DatasetError(f"{odometry}: odometry must cover every frame (within {gt_max_dt} s)")
        self._scale_checked = False

    # -- construction helpers -----------------------------------------------------------------------
    def _pairs(self) -> tuple[F64, list[Path], list[Path]]:
        assoc = self.root / "associations.txt"
        if assoc.is_file():
            rows = read_index(assoc, columns=4)
            return (
                np.array([float(r[0]) for r in rows]),
                [self.root / r[1] for r in rows],
                [self.root / r[3] for r in rows],
            )
        rgb = read_index(self.root / "rgb.txt")
        depth = read_index(self.root / "depth.txt")
        t_rgb = np.array([float(r[0]) for r in rgb])
        t_depth = np.array([float(r[0]) for r in depth])
        ia, ib = associate(t_rgb, t_depth, self.max_dt)
        if len(ia) == 0:
            raise DatasetError(
                f"{self.root}: no colour and depth timestamps lie within max_dt={self.max_dt} s of each other"
            )
        warn_unpaired(self.root, len(ia), ("rgb.txt", len(rgb)), ("depth.txt", len(depth)), self.max_dt)
        return t_rgb[ia], [self.root / rgb[i][1] for i in ia], [self.root / depth[j][1] for j in ib]

    def _intrinsics(self, given: Intrinsics | str | PathLike | None) -> Intrinsics:
        w, h = image_size(self._depth_paths[0])
        wc, hc = image_size(self._rgb_paths[0])
        if (w, h) != (wc, hc):  # say so here: the intrinsics take the depth size, and blame the colour
            raise DatasetError(f"{self._depth_paths[0]}: depth image is {w}x{h} but the colour image "
                               f"{self._rgb_paths[0]} is {wc}x{hc}; expected registered images of one size")
        if isinstance(given, Intrinsics):
            intrinsics = check_intrinsics(given, "intrinsics")
        elif isinstance(given, str) and given in INTRINSICS_PRESETS:
            intrinsics = INTRINSICS_PRESETS[given]
        else:
            path = Path(given) if given is not None else self._find_intrinsics_file()
            if path.exists() and not path.is_file():
                raise DatasetError(f"intrinsics: {path} is not a regular file (a FIFO, device or folder); "
                                   "expected a text file holding a 3x3 matrix or one line 'fx fy cx cy [width height]'")
            if not path.is_file():
                raise DatasetError(
                    f"intrinsics: {given!r} is neither a preset ({', '.join(INTRINSICS_PRESETS)}) nor a file; "
                    "expected a preset or a text file holding a 3x3 matrix or one line "
                    "'fx fy cx cy [width height]'"
                )
            intrinsics = read_intrinsics(path, w, h)  # a file without a size takes the images'
        if (w, h) != (intrinsics.width, intrinsics.height):
            raise DatasetError(
                f"{self._depth_paths[0]}: image is {w}x{h} but the intrinsics expect "
                f"{intrinsics.width}x{intrinsics.height}"
            )
        return intrinsics

    def _find_intrinsics_file(self) -> Path:
        for folder in (self.root, self.root.parent):
            for name in INTRINSICS_FILES:
                if (folder / name).is_file():
                    return folder / name
        raise DatasetError(
            f"{self.root}: no intrinsics given and none of {', '.join(INTRINSICS_FILES)} found here or in the "
            f"parent folder; pass a file or one of the presets {', '.join(INTRINSICS_PRESETS)}"
        )

    def _groundtruth_path(self, given: PathLike | bool | None) -> Path | None:
        if given is False:
            return None
        if given is None or given is True:
            path = self.root / "groundtruth.txt"
            if not path.is_file():
                if given is True:
                    raise DatasetError(f"{path}: no such ground-truth file")
                return None
            return path
        return Path(given)

    def _poses_at_frames(self, path: Path | None, max_dt: float, what: str) -> F64 | None:
        """Poses (n, 4, 4) of the file at each frame (rgbd_mcl.trajectory.poses_at); NaN rows in its gaps."""
        if path is None:
            return None
        traj = read_tum(path)
        poses = traj.poses_at(self._timestamps, max_dt)
        if np.isnan(poses).all():
            raise DatasetError(f"{path}: no {what} pose lies within {max_dt} s of a frame timestamp")
        return poses

    # -- the Dataset protocol -----------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._timestamps)

    def timestamps(self) -> F64:
        return self._timestamps.copy()

    def frame(self, i: int) -> RGBDFrame:
        """Frame ``i``, read from disk now."""
        depth_path, rgb_path = self._depth_paths[i], self._rgb_paths[i]
        depth = read_depth_png(depth_path, self.depth_scale)
        self.intrinsics.check_image(depth.shape, str(depth_path))
        rgb = read_rgb_png(rgb_path)
        self.intrinsics.check_image(rgb.shape, str(rgb_path))
        if not self._scale_checked:
            self._scale_checked = True
            check_depth_scale(depth, str(depth_path), self.depth_scale)
        return RGBDFrame(float(self._timestamps[i]), depth, rgb)

    def frames(self) -> Iterator[RGBDFrame]:
        """Frames in time order, each read when the iterator reaches it."""
        for i in range(len(self)):
            yield self.frame(i)

    def groundtruth(self) -> F64 | None:
        """T_world_base (n, 4, 4) from the ground-truth file (NaN rows where no pose matched), or None."""
        if self._groundtruth is None:
            return None
        if self.groundtruth_frame == "base":
            return self._groundtruth.copy()
        T_world_camera = self._groundtruth
        return np.asarray(T_world_camera @ invert(self.T_base_camera))

    def odometry(self) -> F64 | None:
        """T_odom_base (n, 4, 4) from the ``odometry`` file given (default: the folder's odometry.txt), or None."""
        return None if self._odometry is None else self._odometry.copy()

    @property
    def rgb_paths(self) -> list[Path]:
        return list(self._rgb_paths)

    @property
    def depth_paths(self) -> list[Path]:
        return list(self._depth_paths)
