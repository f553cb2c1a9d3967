"""The figures of one run folder: what ``rgbd-mcl plot RUN_DIR`` writes, and ``demo``/``localize`` after a run.

- ``topdown.png``: the map from above, zoomed to the run; ground truth first (wide, grey, under the
  rest), dead-reckoning odometry (dashed), the estimate with heading arrows and 2-sigma covariance
  ellipses every few metres, particle snapshots; for global runs the initial spread and where it converged.
- ``errors.png``: per-axis error with the reported 3-sigma band, heading error (symmetric-log axis, so a
  180 degree flip does not flatten the rest), ESS and particle count, time per iteration against the
  frame period.
"""

from __future__ import annotations

import json
import math
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl._limits import LimitError, read_regular_file
from rgbd_mcl._types import F64
from rgbd_mcl._validate import shown
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import invert, wrap_angle, xyz_rpy_from_matrix
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import PHASES
from rgbd_mcl.trajectory import read_tum
from rgbd_mcl.viz.maps import pyplot, save, topdown_image

GT_STYLE = {"color": "0.35", "lw": 5.0, "alpha": 0.55, "solid_capstyle": "round", "zorder": 2}
ODOM_STYLE = {"color": "C1", "lw": 1.3, "ls": "--", "zorder": 3}
EST_STYLE = {"color": "C3", "lw": 1.4, "zorder": 5}


def _read_text(path: Path) -> str:
    """A run file's text, within the memory budget (a run folder is a file like any other)."""
    try:
        return read_regular_file(path).decode("utf-8", errors="replace")
    except (OSError, LimitError) as e:
        raise ConfigError(f"{path}: cannot read it: {getattr(e, 'strerror', None) or e}") from e


def iteration_records(log: Path) -> list[dict[str, Any]]:
    """The records of an ``iterations.jsonl``; a half-written last line (a run still going, or killed) is
    left out, any other line that is not an iteration record is an error naming the line."""
    if not log.parent.is_dir():
        raise ConfigError(f"{log.parent}: no such folder; expected a run folder (demo's or localize's)")
    if not log.is_file():
        raise ConfigError(f"{log.parent}: not a run folder (no iterations.jsonl)")
    text = _read_text(log).splitlines()
    records: list[dict[str, Any]] = []
    for number, line in enumerate(text, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except (ValueError, RecursionError) as e:
            if number == len(text):
                break  # written up to where the run stopped
            raise ConfigError(f"{log}:{number}: not a JSON iteration record ({e})") from e
        ok = isinstance(record, dict) and all(
            isinstance(record.get(k), int | float) and not isinstance(record.get(k), bool)
            and math.isfinite(record[k]) for k in ("iteration", "timestamp")) and isinstance(
            record.get("timings_ms"), dict)
        if not ok:
            raise ConfigError(f"{log}:{number}: not an iteration record (expected an object with a finite "
                              "iteration, timestamp and a timings_ms object)")
        records.append(record)
    if not records:
        raise ConfigError(f"{log}: no iterations to plot")
    return records


def _column(lines: list[dict[str, Any]], key: str, shape: tuple[int, ...], missing: float, log: Path) -> F64:
    """One field of every record as a float array of (n, *shape) (``missing`` where a record has none),
    or a ConfigError naming the record and the field."""
    rows = []
    for r in lines:
        value = r.get(key)
        try:
            row = np.full(shape, missing) if value is None else np.asarray(value, np.float64)
            if row.shape != shape:
                raise ValueError(f"shape {row.shape}")
        except (TypeError, ValueError, OverflowError) as e:
            raise ConfigError(f"{log}: iteration record {r.get('iteration')!r:.20}: {key}: expected numbers "
                              f"of shape {shape} ({e})") from e
        rows.append(row)
    return np.array(rows)


def run_summary_of(path: Path) -> dict[str, Any]:
    """A run folder's summary.json (empty when the run has none yet)."""
    if not path.is_file():
        return {}
    try:
        summary = json.loads(_read_text(path))
    except (ValueError, RecursionError) as e:
        raise ConfigError(f"{path}: not a JSON run summary ({e})") from e
    if not isinstance(summary, dict):
        raise ConfigError(f"{path}: not a run summary (expected a JSON object, got {type(summary).__name__})")
    for key, kinds in _SUMMARY_KEYS.items():
        value = summary.get(key)
        if value is not None and (not isinstance(value, kinds) or isinstance(value, bool)):
            raise ConfigError(f"{path}: {key}: expected {' or '.join(k.__name__ for k in kinds)}, got {value!r:.40}")
    return summary


#: The summary's keys the figures read, and what each must be when present.
_SUMMARY_KEYS: dict[str, tuple[type, ...]] = {
    **dict.fromkeys(("ate_rmse_m", "covariance_2sigma_fraction", "covariance_2sigma_expected", "nees_mean"),
                    (int, float)),
    "nees_dof": (int,), "converged_iteration": (int,), "source": (str,), "state": (str,), "mode": (str,),
    "config": (dict,), "inputs": (dict,)}


class RunData:
    """A run folder read back: per-iteration records, trajectories, snapshots and the summary."""

    def __init__(self, run_dir: str | Path) -> None:
        self.dir = Path(run_dir)
        lines = iteration_records(self.dir / "iterations.jsonl")
        self.summary: dict[str, Any] = run_summary_of(self.dir / "summary.json")
        self.T = read_tum(self.dir / "trajectory.txt").poses[: len(lines)]
        lines = lines[: len(self.T)]  # a run stopped mid-frame may have logged one the trajectory lacks
        if not lines:
            raise ConfigError(f"{self.dir / 'trajectory.txt'}: no poses to plot")
        self._say_if_unfinished(len(lines))
        log = self.dir / "iterations.jsonl"
        self.t = _column(lines, "timestamp", (), np.nan, log)
        self.iteration = _column(lines, "iteration", (), np.nan, log).astype(np.int64)
        self.cov = _column(lines, "covariance", (6, 6), 0.0, log)
        self.ess = _column(lines, "ess", (), np.nan, log)
        self.widened = _column(lines, "widened", (), 0.0, log) != 0
        self.particles = _column(lines, "particles", (), np.nan, log)
        self.cluster_weight = _column(lines, "cluster_weight", (), np.nan, log)
        # the filter's phases (old runs have three, "sample" is not one), each checked like any field
        phases = [{p: r["timings_ms"].get(p) for p in PHASES} | {"iteration": r["iteration"]} for r in lines]
        self.iteration_ms = np.nansum([_column(phases, p, (), np.nan, log) for p in PHASES], axis=0)
        self.gt = self._matched("groundtruth.txt")
        odom = self._matched("odometry.txt")
        self.odometry = None
        if odom is not None and np.isfinite(odom[0]).all():
            start = self.gt[0] if self.gt is not None and np.isfinite(self.gt[0]).all() else self.T[0]
            self.odometry = start @ invert(odom[0]) @ odom  # dead reckoning from the start, in the map
        config = self.summary.get("config") or {}
        self.planar = (self.summary.get("state") or config.get("state", "planar")) == "planar"
        self.global_start = self.summary.get("mode") == "global"
        self.snapshots = []
        if (self.dir / "particles.npz").is_file():
            from rgbd_mcl.pipeline.snapshots import read_snapshots

            try:
                self.snapshots = read_snapshots(self.dir / "particles.npz")
            except (OSError, EOFError, KeyError, ValueError, IndexError, zipfile.BadZipFile) as e:
                raise ConfigError(f"{self.dir / 'particles.npz'}: not a readable particle snapshot file ({e}); "
                                  "move it away to plot the rest") from e

    def _say_if_unfinished(self, poses: int) -> None:
        """A run whose summary has no end: still going, or killed where no handler runs."""
        from rgbd_mcl.pipeline.results import run_ended_unsaid

        gone = run_ended_unsaid(self.summary)
        if gone is None:
            return
        pid = self.summary["process"]["pid"]
        state = (f"its process ({pid}) is gone without writing how the run ended: killed (kill -9, the "
                 "out-of-memory killer) or the machine went down" if gone else f"still running (process {pid})")
        warnings.warn(f"{self.dir}: {state}; drawn from the {poses} poses its files hold", stacklevel=3)

    def _matched(self, name: str) -> F64 | None:
        """Poses of ``name`` at each iteration's timestamp (NaN where it has none), or None."""
        path = self.dir / name
        if not path.is_file() or path.stat().st_size == 0:
            return None
        traj = read_tum(path)
        if len(traj.timestamps) == 0:  # a header the run wrote before its first frame
            return None
        out = np.full((len(self.t), 4, 4), np.nan)
        j = np.clip(np.searchsorted(traj.timestamps, self.t), 1, len(traj.timestamps) - 1) if len(traj.timestamps) > 1 \
            else np.zeros(len(self.t), int)
        for k, tk in enumerate(self.t):
            for cand in {int(j[k]) - 1, int(j[k])} if len(traj.timestamps) > 1 else {0}:
                if abs(traj.timestamps[cand] - tk) < 1e-4:
                    out[k] = traj.poses[cand]
        return out if np.isfinite(out).any() else None

    def converged_iteration(self) -> int | None:
        """As the run's summary says (the same rule, rgbd_mcl.pipeline.snapshots.ConvergenceWatch)."""
        value = self.summary.get("converged_iteration")
        return None if value is None else int(value)

    def map(self, point_map: ColorPointMap | None) -> ColorPointMap | None:
        if point_map is not None:
            return point_map
        candidates = [self.dir / "map.ply"]
        source = (self.summary.get("inputs") or {}).get("map")
        if isinstance(source, str) and source:
            candidates += [Path(source), self.dir / source]
        for path in candidates:
            if path.is_file():
                from rgbd_mcl.map.disk_cache import read_map_cached

                return read_map_cached(path, allow_no_color=True, drop_non_finite=True)
        if isinstance(source, str) and source:  # a map the run named, moved or deleted since
            warnings.warn(f"{self.dir}: the run's map {source} is not there; drawn without a map (give --map)",
                          stacklevel=2)
        return None


def _nice(value: float) -> float:
    """The next of 1, 2, 5 times a power of ten at or above ``value`` (a readable axis threshold)."""
    power = 10.0 ** np.floor(np.log10(value))
    return float(next(m * power for m in (1.0, 2.0, 5.0, 10.0) if m * power >= value * (1 - 1e-9)))


def _every_metres(xy: F64, spacing: float) -> list[int]:
    """Indices of ``xy`` (n, 2) about ``spacing`` metres apart along the path."""
    steps = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    marks = np.arange(0.0, steps[-1] + 1e-9, spacing)
    return sorted(set(np.searchsorted(steps, marks).clip(0, len(xy) - 1).tolist()))


def plot_topdown_run(data: RunData, point_map: ColorPointMap | None, path: Path) -> Path:
    """The top-down figure (see the module docstring)."""
    from matplotlib.patches import Ellipse

    plt = pyplot()
    est = data.T[:, :2, 3]
    xy_all = [est] + ([data.gt[:, :2, 3]] if data.gt is not None else [])
    if data.global_start and data.snapshots:
        xy_all.append(data.snapshots[0].poses[:, :2])
    pts = np.concatenate([p[np.isfinite(p).all(axis=1)] for p in xy_all])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    margin = max(0.4, 0.08 * float(np.max(hi - lo)))
    lo, hi = lo - margin, hi + margin
    length = float(np.sum(np.hypot(*np.diff(est, axis=0).T)))
    span = float(np.max(hi - lo))
    fig_w = 10.0
    fig, ax = plt.subplots(figsize=(fig_w, min(12.0, max(4.0, fig_w * (hi[1] - lo[1]) / (hi[0] - lo[0])) + 0.6)),
                           dpi=120)
    try:
        if point_map is not None and len(point_map):
            # a 6-DOF map need not be z-up (a hand-held camera's is often y-up): project it whole
            image, extent = topdown_image(point_map, resolution=max(0.01, span / 800),
                                          max_height=2.2 if data.planar else np.inf,
                                          floor_dim=0.65 if data.planar else 0.0)
            ax.imshow(image, extent=extent, interpolation="nearest", zorder=0)
        if data.gt is not None:
            ax.plot(data.gt[:, 0, 3], data.gt[:, 1, 3], label="ground truth", **GT_STYLE)
        if data.odometry is not None:
            ax.plot(data.odometry[:, 0, 3], data.odometry[:, 1, 3], label="odometry only", **ODOM_STYLE)
        # particle snapshots: each a small cloud, darker where the weight is higher
        for k, snap in enumerate(data.snapshots):
            initial = k == 0 and data.global_start
            w = snap.weights / max(snap.weights.max(), 1e-300)
            ax.scatter(snap.poses[:, 0], snap.poses[:, 1], s=2 if initial else 3, c="C6" if initial else "C0",
                       alpha=0.35 if initial else np.clip(0.15 + 0.6 * w, 0, 1), lw=0, zorder=4,
                       label="initial particles" if initial else (
                           "particle snapshots" if k == int(data.global_start) else None))
        ax.plot(est[:, 0], est[:, 1], label="estimate", **EST_STYLE)
        spacing = max(0.25, length / 20)
        marks = _every_metres(est, spacing)
        yaw = np.arctan2(data.T[marks, 1, 0], data.T[marks, 0, 0])
        ax.quiver(est[marks, 0], est[marks, 1], np.cos(yaw), np.sin(yaw), color="C3", angles="xy",
                  scale_units="xy", scale=1.0 / (0.35 * spacing), width=0.004, zorder=6,
                  label="heading (base_link x)")
        sig = np.sqrt(np.clip([np.linalg.eigvalsh(data.cov[i, :2, :2]).max() for i in marks], 0, None))
        # ellipses far smaller than the arrows would be invisible: magnify them, and say by how much
        magnify = 1.0
        if sig.size and 2 * np.median(sig) < 0.05 * spacing:
            magnify = float(10 ** np.ceil(np.log10(0.05 * spacing / max(2 * np.median(sig), 1e-9))))
        for n, i in enumerate(marks):
            vals, vecs = np.linalg.eigh(data.cov[i, :2, :2])  # ascending: the major axis is the last
            major, minor = (4.0 * magnify * np.sqrt(np.clip(vals[::-1], 0, None))).tolist()
            label = (f"2σ covariance (×{magnify:g})" if magnify > 1 else "2σ covariance") if n == 0 else None
            ax.add_patch(Ellipse((float(est[i, 0]), float(est[i, 1])), major, minor,
                                 angle=float(np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))), fill=False,
                                 ec="C4", lw=1.1, zorder=6, label=label))
        converged = data.converged_iteration()
        if data.global_start and converged is not None:
            ax.plot(*est[converged], "*", ms=16, mfc="gold", mec="k", zorder=7,
                    label=f"converged (iteration {converged})")
        ax.plot(*est[0], "o", color="C3", ms=6, zorder=7)
        ax.plot(*est[-1], "s", color="C3", ms=6, zorder=7)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(alpha=0.25)
        legend = ax.legend(loc="best", fontsize=9, framealpha=0.9)
        for handle in legend.legend_handles:  # the particles' dots, too small to see in the legend
            if hasattr(handle, "set_sizes"):
                handle.set_sizes([25.0])
        s = data.summary
        title = f"{shown(s.get('source', data.dir.name))}: {length:.1f} m, {len(est)} iterations"
        if s.get("ate_rmse_m") is not None:
            title += f", ATE {100 * s['ate_rmse_m']:.1f} cm"
        if s.get("covariance_2sigma_fraction") is not None:
            title += f", {100 * s['covariance_2sigma_fraction']:.0f} % inside 2σ"
        view = "map from above" if data.planar else "map projected on x-y"
        ax.set_title(title + f"\n{view}; arrows and ellipses every {spacing:.1f} m", fontsize=11)
        return save(fig, path)
    finally:
        plt.close(fig)


def plot_errors_run(data: RunData, path: Path) -> Path:
    """The error and filter-state figure (see the module docstring)."""
    plt = pyplot()
    axes_names = ["x", "y"] if data.planar else ["x", "y", "z"]
    rows = len(axes_names) + 3
    fig, axes = plt.subplots(rows, 1, figsize=(10.0, 1.9 * rows + 0.8), dpi=120, sharex=True)
    t = data.t - data.t[0]
    try:
        sigma = np.sqrt(np.clip(np.diagonal(data.cov, axis1=1, axis2=2), 0, None))
        err = None
        if data.gt is not None:
            e_xyz = data.T[:, :3, 3] - data.gt[:, :3, 3]
            yaw_e = wrap_angle(xyz_rpy_from_matrix(data.T)[1][:, 2] - xyz_rpy_from_matrix(
                np.where(np.isfinite(data.gt), data.gt, np.eye(4)))[1][:, 2])
            yaw_e[~np.isfinite(data.gt).all(axis=(1, 2))] = np.nan
            err = np.c_[e_xyz, np.degrees(yaw_e)]
        for k, name in enumerate(axes_names):
            ax = axes[k]
            ax.fill_between(t, -300 * sigma[:, k], 300 * sigma[:, k], color="C4", alpha=0.25, lw=0,
                            label="reported ±3σ")
            if err is not None:
                ax.plot(t, 100 * err[:, k], color="C3", lw=1.0, label="error (estimate − truth)")
            ax.axhline(0, color="0.5", lw=0.6)
            ax.set_ylabel(f"{name} error [cm]")
            ax.grid(alpha=0.3)
        axes[0].legend(loc="upper right", fontsize=8, ncol=2)
        ax = axes[len(axes_names)]
        s_yaw = np.degrees(sigma[:, 5])
        ax.fill_between(t, -3 * s_yaw, 3 * s_yaw, color="C4", alpha=0.25, lw=0, label="reported ±3σ")
        if err is not None:
            ax.plot(t, err[:, 3], color="C3", lw=1.0)
        # linear within the usual band, logarithmic beyond: a flip to 180 degrees stays on the axis
        lt = _nice(max(0.2, 1.5 * float(np.nanmedian(3 * s_yaw))))
        ax.set_yscale("symlog", linthresh=lt, linscale=2.0)
        ticks = sorted({0.0, lt, -lt, *[v for m in (5, 30, 180) if m > 4 * lt for v in (m, -m)]})
        ax.set_yticks(ticks)
        ax.set_yticklabels([f"{v:.3g}" for v in ticks])
        ax.set_ylim(-200, 200)
        ax.set_ylabel("heading error [deg]\n(symlog)")
        ax.grid(alpha=0.3)
        ax = axes[len(axes_names) + 1]
        ax.plot(t, data.ess, color="C0", lw=1.0, label="effective sample size")
        ax.plot(t, data.particles, color="0.3", lw=1.2, ls="--", label="particles")
        top_count = 1.25 * np.nanmax(data.particles)  # room for the legend above the count
        if data.widened.any():  # where the camera disagreed with the odometry (rgbd_mcl.mcl.adaptation)
            ax.plot(t[data.widened], np.full(int(data.widened.sum()), 0.04 * top_count), "|", color="C1", ms=8,
                    label=f"motion noise widened ({int(data.widened.sum())} frames)")
        ax.set_ylim(0, top_count)
        ax.set_ylabel("particles")
        ax.legend(loc="upper right", fontsize=8, ncol=2)
        ax.grid(alpha=0.3)
        ax = axes[-1]
        ax.plot(t, data.iteration_ms, color="C2", lw=0.8, label="time per iteration")
        period = np.median(np.diff(data.t)) * 1e3 if len(t) > 1 else np.nan
        if np.isfinite(period) and period > 0:
            ax.axhline(period, color="k", lw=1.0, ls=":", label=f"frame period {period:.0f} ms")
        top = max(3.0 * float(np.nanmedian(data.iteration_ms)), 1.3 * period if np.isfinite(period) else 0.0)
        ax.set_ylim(0, top)
        over = np.flatnonzero(data.iteration_ms > top)
        if over.size:  # the first iteration compiles kernels: show it without letting it set the scale
            ax.plot(t[over], np.full(over.size, 0.97 * top), "^", color="C2", ms=5)
            ax.annotate(f"{over.size} off scale (max {data.iteration_ms.max():.0f} ms)", (t[over[0]], 0.97 * top),
                        xytext=(8, -12), textcoords="offset points", fontsize=8, color="C2")
        ax.set_ylabel("time [ms]")
        ax.set_xlabel("time [s]")
        ax.legend(loc="upper right", fontsize=8, ncol=2)
        ax.grid(alpha=0.3)
        s = data.summary
        title = f"{shown(s.get('source', data.dir.name))}: errors and filter state"
        if all(s.get(k) is not None for k in ("nees_mean", "nees_dof", "covariance_2sigma_fraction",
                                               "covariance_2sigma_expected")):
            title += (f" — {100 * s['covariance_2sigma_fraction']:.0f} % inside 2σ "
                      f"(consistent: {100 * s['covariance_2sigma_expected']:.0f} %), NEES {s['nees_mean']:.2f} "
                      f"(consistent: {s['nees_dof']})")
        axes[0].set_title(title, fontsize=10)
        return save(fig, path)
    finally:
        plt.close(fig)


def plot_run(run_dir: str | Path, point_map: ColorPointMap | None = None, out: str | Path | None = None) -> list[Path]:
    """Write topdown.png and errors.png for the run in ``run_dir`` (into ``out``, default the run folder);
    the map is ``point_map``, the run's map.ply or the map its summary names (none: no background)."""
    data = RunData(run_dir)
    target = Path(out) if out is not None else data.dir
    return [plot_topdown_run(data, data.map(point_map), target / "topdown.png"),
            plot_errors_run(data, target / "errors.png")]
