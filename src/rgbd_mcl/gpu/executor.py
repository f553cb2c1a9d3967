"""The ``cuda`` execution strategy: the correction on the GPU, every other phase on the CPU.

A drop-in ``Executor``: the filter hands it the same ``KernelCall``s as any other strategy. The
"correct" phase's fused likelihood kernel runs on the device (``CudaCorrection``); prediction,
resampling and the pose composition run on ``threads`` CPU threads (the pool, or the calling thread
for one).
"""

from __future__ import annotations

from rgbd_mcl.gpu.correction import CudaCorrection
from rgbd_mcl.mcl import _likelihood_kernels as lk
from rgbd_mcl.mcl.executor import Executor, ExecutorBase, KernelCall, SerialExecutor


class CudaExecutor(ExecutorBase):
    """The correction on a CUDA GPU, the other phases on ``threads`` CPU threads."""

    name = "cuda"

    def __init__(self, threads: int = 1) -> None:
        super().__init__(threads)
        self.correction = CudaCorrection()  # raises ConfigError first when there is no GPU
        from rgbd_mcl.parallel import PoolExecutor

        self.cpu: Executor = PoolExecutor(threads) if threads > 1 else SerialExecutor()

    def run(self, call: KernelCall, start: int, end: int) -> None:
        if call.phase == "correct" and call.kernel is lk.log_likelihood:
            self.correction.log_likelihood(call.args, start, end, self.cpu)
        else:
            self.cpu.run(call, start, end)

    def close(self) -> None:
        self.cpu.close()
