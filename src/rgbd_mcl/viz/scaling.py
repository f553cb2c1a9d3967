"""The thread-scaling figure (paper Fig. 8) from rgbd_mcl.studies.scaling records."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.viz.maps import pyplot, save


def plot_thread_scaling(
    records: Sequence[Mapping[str, Any]], path: str | Path, cores: int | None = None, title: str | None = None,
) -> Path:
    """Write the paper's Fig. 8 as PNG: mean response time per iteration (ms) against threads, one line
    per strategy, one panel per particle count; serial (one thread by definition) is a dotted level,
    and ``cores`` a vertical mark. The time axis turns logarithmic when a panel spans more than 10x. ``records`` as rgbd_mcl.studies.scaling.thread_scaling returns them."""
    plt = pyplot()
    if not records:
        raise ConfigError("no records to plot")
    particles = sorted({int(r["particles"]) for r in records})
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    plain = FuncFormatter(lambda v, _: f"{v:g}")
    cols = min(len(particles), 3)  # wrap to rows: every panel stays readable
    rows_n = -(-len(particles) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(6.0 * cols, 4.8 * rows_n), dpi=120, squeeze=False)
    for ax in axes.flat[len(particles):]:
        ax.set_visible(False)
    try:
        for ax, n in zip(axes.flat, particles):
            rows = [r for r in records if int(r["particles"]) == n]
            strategies = list(dict.fromkeys(str(r["strategy"]) for r in rows))
            for i, s in enumerate(strategies):
                pts = sorted((int(r["threads"]), float(r["mean_ms"])) for r in rows if r["strategy"] == s)
                t, ms = np.array(pts).T
                style = {"color": "0.45" if s.endswith("baseline") else f"C{i}", "label": s}
                if len(pts) == 1 and s == "serial":
                    ax.axhline(ms[0], ls=":", lw=1.4, **style)
                else:
                    ax.plot(t, ms, "--" if s.endswith("baseline") else "-", marker="o", ms=4, lw=1.6, **style)
            if cores:
                ax.axvline(cores, color="0.6", lw=0.8, ls="--", label=f"{cores} cores")
            threads = sorted({int(r["threads"]) for r in rows})
            ax.set_xticks(threads)
            means = [float(r["mean_ms"]) for r in rows]
            if max(means) > 10 * min(means):  # a slow baseline would flatten ours into the axis
                ax.set_yscale("log")
                ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))  # 10 20 50 100 ...
                ax.yaxis.set_major_formatter(plain)  # "20", not "2x10^1"
                ax.yaxis.set_minor_formatter(NullFormatter())
            else:
                ax.set_ylim(bottom=0)
            ax.xaxis.set_major_formatter(plain)
            ax.tick_params(labelsize=10)
            ax.set_xlabel("threads")
            ax.set_ylabel("mean time per iteration [ms]")
            first = rows[0]
            ax.set_title(f"{n} particles, {first['points']} points")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        if title:
            fig.suptitle(title)
        return save(fig, path)
    finally:
        plt.close(fig)
