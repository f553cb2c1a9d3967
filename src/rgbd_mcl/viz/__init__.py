"""Plots (optional extra ``viz``: matplotlib). Nothing in the core imports this package.

``maps``: top-down map rasters and routes; ``run_plots``: the figures of one run folder (what
``rgbd-mcl plot`` writes); ``scaling``: the thread-scaling figure.
"""

from rgbd_mcl.viz.maps import plot_errors, plot_topdown, topdown_image
from rgbd_mcl.viz.scaling import plot_thread_scaling

__all__ = ["plot_errors", "plot_thread_scaling", "plot_topdown", "topdown_image"]
