"""The filter's compiled pieces that other packages build on (the GPU backend's CPU half, the simulator
and studies drawing from the filter's random streams), so nothing outside ``mcl/`` imports a private
module. The compiled code stays in the ``_*`` modules, whose sources key the numba cache."""

from rgbd_mcl.mcl._kernels import camera_pose
from rgbd_mcl.mcl._likelihood_kernels import log_likelihood
from rgbd_mcl.mcl._random import generator

__all__ = ["camera_pose", "generator", "log_likelihood"]
