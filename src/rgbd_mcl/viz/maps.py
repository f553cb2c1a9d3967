"""Top-down map plots and the shared matplotlib set-up (optional extra ``viz``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl._files import replacing
from rgbd_mcl._types import F64, U8
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.point_map import ColorPointMap


def pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as error:
        raise ConfigError("plotting needs matplotlib: pip install 'rgbd-mcl[viz]'") from error
    matplotlib.use("Agg")  # files only; never needs a display
    import matplotlib.pyplot as plt

    return plt


def topdown_image(
    point_map: ColorPointMap,
    resolution: float = 0.02,
    floor_band: float = 0.05,
    max_height: float = 2.2,
    floor_dim: float = 0.65,
) -> tuple[U8, tuple[float, float, float, float]]:
    """A top-down RGB raster (rows = y from the top, cols = x) of the map and its extent (x0, x1, y0, y1).

    Each cell shows its highest point below ``max_height`` (so a ceiling does not hide the room); floor
    points (within ``floor_band`` of the lowest z) are blended towards white by ``floor_dim`` so walls
    and furniture stand out. Empty cells are white."""
    if len(point_map) == 0:
        raise ConfigError("map is empty: nothing to plot")
    xyz = point_map.xyz.astype(np.float64)
    rgb = point_map.rgb.astype(np.float64)
    z0 = float(np.percentile(xyz[:, 2], 1))
    keep = xyz[:, 2] < z0 + max_height
    xyz, rgb = xyz[keep], rgb[keep]
    floor = xyz[:, 2] < z0 + floor_band
    rgb[floor] = rgb[floor] * (1.0 - floor_dim) + 255.0 * floor_dim
    # cells on multiples of the resolution, so the raster does not shift with the map's extent
    lo, hi = np.floor(xyz[:, :2].min(axis=0) / resolution) * resolution, xyz[:, :2].max(axis=0)
    shape = (int((hi[1] - lo[1]) / resolution) + 1, int((hi[0] - lo[0]) / resolution) + 1)
    col = ((xyz[:, 0] - lo[0]) / resolution).astype(np.int64)
    row = shape[0] - 1 - ((xyz[:, 1] - lo[1]) / resolution).astype(np.int64)
    image = np.full(shape + (3,), 255, np.uint8)
    # painting in increasing height leaves the highest point of each cell on top
    order = np.argsort(xyz[:, 2], kind="stable")
    image[row[order], col[order]] = np.clip(rgb[order], 0, 255).astype(np.uint8)
    return image, (
        float(lo[0]),
        float(lo[0] + shape[1] * resolution),
        float(lo[1]),
        float(lo[1] + shape[0] * resolution),
    )


def plot_topdown(
    point_map: ColorPointMap,
    trajectories: Mapping[str, F64],
    path: str | Path,
    rooms: Sequence[tuple[str, tuple[float, float]]] = (),
    title: str | None = None,
    resolution: float = 0.02,
) -> Path:
    """Write a top-down PNG of the map with trajectories ((n, 2+) x, y per label, metres) drawn over it
    and room names at given (x, y) positions. Returns the path written."""
    plt = pyplot()
    image, extent = topdown_image(point_map, resolution)
    width = extent[1] - extent[0]
    height = extent[3] - extent[2]
    fig, ax = plt.subplots(figsize=(10.0, 10.0 * height / max(width, 1e-6) + 0.8), dpi=120)
    try:
        ax.imshow(image, extent=extent, interpolation="nearest")
        for i, (label, xy) in enumerate(trajectories.items()):
            xy = np.asarray(xy, float)
            ax.plot(xy[:, 0], xy[:, 1], lw=1.6, color=f"C{i}", label=label)
            ax.plot(xy[0, 0], xy[0, 1], "o", color=f"C{i}", ms=5)
            ax.plot(xy[-1, 0], xy[-1, 1], "s", color=f"C{i}", ms=5)
        for name, (x, y) in rooms:
            ax.text(
                x,
                y,
                name.replace("_", " "),
                ha="center",
                va="center",
                fontsize=11,
                color="0.15",
                bbox={"boxstyle": "round", "fc": "white", "ec": "0.6", "alpha": 0.75},
            )
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        if trajectories:
            ax.legend(loc="upper right", fontsize=9, framealpha=0.85)
        ax.set_title(title or f"map: {len(point_map):,} points")
        return save(fig, path)
    finally:
        plt.close(fig)


def save(fig: Any, path: str | Path) -> Path:
    """Lay out and write ``fig`` as PNG, creating the folder: whole or not at all (a full disk leaves no
    half image), an error naming it."""
    fig.tight_layout()
    out = Path(path)
    with replacing(out) as tmp:
        fig.savefig(tmp, format="png")
    return out


def plot_errors(
    timestamps: F64, position_error_m: F64, yaw_error_deg: F64, path: str | Path,
    odometry_error_m: F64 | None = None, title: str | None = None,
) -> Path:
    """Write a PNG of position error (m) and heading error (deg) against time (s), odometry for scale."""
    plt = pyplot()
    fig, (ax_p, ax_y) = plt.subplots(2, 1, figsize=(10.0, 6.0), dpi=120, sharex=True)
    try:
        ax_p.plot(timestamps, position_error_m * 100, color="C2", lw=1.2, label="filter")
        if odometry_error_m is not None:
            ax_p.plot(timestamps, odometry_error_m * 100, color="C1", lw=1.0, ls="--", label="odometry only")
        ax_p.set_ylabel("position error [cm]")
        ax_p.set_yscale("symlog", linthresh=1.0)
        ax_p.grid(alpha=0.3)
        ax_p.legend(loc="upper left", fontsize=9)
        ax_y.plot(timestamps, yaw_error_deg, color="C2", lw=1.2)
        ax_y.set_ylabel("heading error [deg]")
        ax_y.set_xlabel("time [s]")
        ax_y.grid(alpha=0.3)
        ax_p.set_title(title or "localization error")
        return save(fig, path)
    finally:
        plt.close(fig)
