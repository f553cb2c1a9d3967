"""GPU backend (the paper's future work): the correction phase on a CUDA GPU through numba.cuda.

``make_executor("cuda", threads)`` (``--strategy cuda``) scores the likelihood on the device with the
grid (exact, bit-identical best match costs) or the lookup index; the other phases stay on ``threads``
CPU threads. Needs the ``gpu`` extra and an NVIDIA GPU, or ``NUMBA_ENABLE_CUDASIM=1`` (numba's CUDA
simulator: slow, for tests). Nothing here imports ``numba.cuda`` until an executor is made.
"""

from rgbd_mcl.gpu.correction import CudaCorrection, require_cuda
from rgbd_mcl.gpu.executor import CudaExecutor

__all__ = ["CudaCorrection", "CudaExecutor", "require_cuda"]
