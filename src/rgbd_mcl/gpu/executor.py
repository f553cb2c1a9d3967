"""The ``cuda`` execution strategy: the correction on the GPU, every other phase on the CPU.

A drop-in ``Executor``: the filter hands it the same ``KernelCall``s as any other strategy. The
"correct" phase's fused likelihood kernel runs on the device (``CudaCorrection``); prediction,
resampling and the pose composition run on the CPU executor it is given (rgbd_mcl.parallel.make_executor
gives it the pool, or the calling thread for one thread), so this package needs nothing above the filter.
"""

from __future__ import annotations

from rgbd_mcl.gpu.correction import CudaCorrection
from rgbd_mcl.mcl.executor import Executor, ExecutorBase, KernelCall, SerialExecutor
from rgbd_mcl.mcl.kernels import log_likelihood


class CudaExecutor(ExecutorBase):
    """The correction on a CUDA GPU, the other phases on ``cpu`` (default: the calling thread); closing
    this closes ``cpu``."""

    name = "cuda"

    def __init__(self, cpu: Executor | None = None) -> None:
        self.correction = CudaCorrection()  # raises ConfigError first when there is no GPU
        self.cpu: Executor = SerialExecutor() if cpu is None else cpu
        super().__init__(self.cpu.threads)

    def run(self, call: KernelCall, start: int, end: int) -> None:
        if call.phase == "correct" and call.kernel is log_likelihood:
            self.correction.log_likelihood(call.args, start, end, self.cpu)
        else:
            self.cpu.run(call, start, end)

    def close(self) -> None:
        self.cpu.close()
