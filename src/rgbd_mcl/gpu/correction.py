"""The correction phase on a CUDA GPU: the likelihood of ``mcl._likelihood_kernels.log_likelihood`` for
every (particle, point) pair, with the grid (exact) or the lookup index.

Per iteration the CPU composes the particles' camera poses (``_cpu_kernels.camera_poses``, through the
CPU executor), the poses and the observed points go to the device, the kernels score every pair and
reduce each particle's terms in a fixed order, and the log-likelihoods come back. The map's arrays
stay on the device between iterations (``DeviceMap``, cached by the identity of the index's kernel
arrays). ``numba.cuda`` is imported when a ``CudaCorrection`` is made, not before.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from typing import Any, NamedTuple

import numpy as np

from rgbd_mcl._types import F32, F64
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.kernels import GridArrays, LookupArrays
from rgbd_mcl.mcl.executor import Executor, KernelCall, SerialExecutor

#: Threads a launch aims for: with few particles each takes several lanes (slices of the points), so
#: that 200 particles still fill a GPU; with a million, one lane each.
TARGET_THREADS = 1 << 18
#: Maps kept on the device at once (the filter uses one; a study may alternate two).
MAP_CACHE = 2
#: The indexes the kernels read.
GPU_INDEX_NAMES = ("grid", "lookup")
INSTALL_HINT = ("it needs an NVIDIA GPU with its driver and the gpu extra (pip install 'rgbd-mcl[gpu]'), or "
                "NUMBA_ENABLE_CUDASIM=1 set before starting (numba's slow CUDA simulator)")


def require_cuda() -> Any:
    """``numba.cuda`` when a GPU (or the simulator) is there; a ConfigError naming the extra otherwise."""
    try:
        from numba import config, cuda
    except ImportError as error:  # pragma: no cover - numba always ships a numba.cuda module
        raise ConfigError(f"strategy cuda: numba.cuda cannot be imported ({error}); {INSTALL_HINT}") from error
    if config.ENABLE_CUDASIM:  # type: ignore[attr-defined]
        return cuda
    if os.environ.get("NUMBA_ENABLE_CUDASIM", "0") not in ("", "0"):
        raise ConfigError("strategy cuda: NUMBA_ENABLE_CUDASIM was set after numba was imported; set it "
                          "before the program starts")
    if not cuda.is_available():  # type: ignore[no-untyped-call]
        raise ConfigError(f"strategy cuda: no CUDA GPU or driver found; {INSTALL_HINT}")
    return cuda


def lanes_for(n: int, m: int) -> int:
    """Slices of the m points per particle for n particles (a function of n and m only, so the
    reduction order, and the result, never depend on the device)."""
    return max(1, min(m, -(-TARGET_THREADS // max(n, 1))))


class DeviceMap(NamedTuple):
    """An index's kernel arrays on the device in the kernels' one layout (see ``_kernels``)."""

    kind: str  # "grid" or "lookup": which kernels read it
    arrays: tuple[Any, ...]  # xyz, hsv, order, fp, ip, ta, tb, near, hkeys


def host_layout(arrays: Any) -> tuple[str, tuple[np.ndarray, ...]]:
    """(kind, host arrays in the kernels' layout) for a ``GridArrays`` or ``LookupArrays``."""
    one_u8, one_i64 = np.zeros(1, np.uint8), np.full(1, -1, np.int64)
    common = (np.ascontiguousarray(arrays.xyz).reshape(-1), np.ascontiguousarray(arrays.hsv).reshape(-1),
              np.ascontiguousarray(arrays.order, np.int64))
    if isinstance(arrays, GridArrays):
        dense = arrays.starts.shape[0] > 0
        fp = np.array([*arrays.origin, arrays.cell, arrays.radius], np.float64)
        ip = np.array([*arrays.dims, int(dense)], np.int64)
        # one-element placeholders: a device array of size 0 is not allocated everywhere
        starts = arrays.starts if dense else np.zeros(1, np.int32)
        near = arrays.near if dense and arrays.near.size else one_u8
        tables = (np.ascontiguousarray(starts, np.int32), np.ascontiguousarray(arrays.hruns, np.int32).reshape(-1),
                  np.ascontiguousarray(near, np.uint8), np.ascontiguousarray(arrays.hkeys, np.int64))
        return "grid", (*common, fp, ip, *tables)
    if isinstance(arrays, LookupArrays):
        fp = np.array([*arrays.origin, arrays.inv_voxel, 0.0], np.float64)
        ip = np.array([*arrays.cdims, 0], np.int64)
        return "lookup", (*common, fp, ip, np.ascontiguousarray(arrays.coarse, np.int32),
                          np.ascontiguousarray(arrays.fine, np.int32), one_u8, one_i64)
    raise _unsupported(type(arrays).__name__.removesuffix("Arrays").lower())


def check_index(name: str) -> None:
    """A ConfigError unless the GPU correction can read index ``name``."""
    if name not in GPU_INDEX_NAMES:
        raise _unsupported(name)


def _unsupported(name: str) -> ConfigError:
    return ConfigError(f"strategy cuda: the GPU correction supports the grid and lookup indexes, not {name!r}")


class CudaCorrection:
    """Scores the filter's ``likelihood_call`` on the GPU; one per executor (it owns the map cache)."""

    def __init__(self) -> None:
        self.cuda = require_cuda()
        from rgbd_mcl.gpu import _kernels  # compiles nothing yet: kernels compile on first launch

        self._kernels = _kernels
        self._maps: OrderedDict[int, tuple[Any, DeviceMap]] = OrderedDict()
        self._buffers: dict[str, Any] = {}  # per-iteration device arrays, reused while the sizes hold
        #: Corrections scored on the device so far.
        self.calls = 0

    def device_map(self, arrays: Any) -> DeviceMap:
        """The device copy of an index's kernel arrays, uploaded on first use. The cache holds the host
        tuple too, so its id cannot be reused by another map while the entry lives."""
        key = id(arrays)
        hit = self._maps.get(key)
        if hit is not None and hit[0] is arrays:
            self._maps.move_to_end(key)
            return hit[1]
        kind, host = host_layout(arrays)
        entry = DeviceMap(kind, tuple(self.cuda.to_device(a) for a in host))
        self._maps[key] = (arrays, entry)
        while len(self._maps) > MAP_CACHE:
            self._maps.popitem(last=False)
        return entry

    def _upload(self, name: str, host: np.ndarray) -> Any:
        """``host`` on the device, in last iteration's buffer when the shape is the same (no allocation)."""
        buf = self._buffers.get(name)
        if buf is None or buf.shape != host.shape or buf.dtype != host.dtype:
            buf = self._buffers[name] = self.cuda.to_device(host)
        else:
            buf.copy_to_device(host)
        return buf

    def _empty(self, name: str, shape: tuple[int, ...]) -> Any:
        buf = self._buffers.get(name)
        if buf is None or buf.shape != shape:
            buf = self._buffers[name] = self.cuda.device_array(shape, np.float64)
        return buf

    def _poses(self, states: F64, T_base_cam: F64, start: int, end: int, cpu: Executor) -> Any:
        from rgbd_mcl.gpu._cpu_kernels import camera_poses

        poses = np.empty((12, end - start))
        cpu.run(KernelCall(camera_poses, (states, T_base_cam, poses, start), "correct"), start, end)
        return self._upload("poses", poses)

    def _blocks(self, threads: int) -> int:
        return max(1, -(-threads // self._kernels.BLOCK))

    def log_likelihood(self, args: tuple[Any, ...], start: int, end: int, cpu: Executor | None = None) -> None:
        """Run a ``likelihood_call``'s arguments for particles [start, end): writes ``out[start:end]``."""
        arrays, states, T_bc, pts, hsv, inv2s2, radius, k, inv2c2, outlier, use_sum, out = args
        n, m = end - start, pts.shape[0]
        if n <= 0:
            return
        _check_k(k, self._kernels.K_MAX)
        dmap = self.device_map(arrays)
        terms, finish, _ = self._kernels.KERNELS[dmap.kind]
        poses = self._poses(states, T_bc, start, end, cpu or SerialExecutor())
        lanes = lanes_for(n, m)
        partial, d_out = self._empty("partial", (lanes, n)), self._empty("out", (n,))
        terms[self._blocks(n * lanes), self._kernels.BLOCK](
            *dmap.arrays, poses, self._upload("pts", pts), self._upload("hsv", hsv), self._upload("inv2s2", inv2s2),
            float(radius), int(k), float(inv2c2), float(outlier), bool(use_sum), n, lanes, partial)
        finish[self._blocks(n), self._kernels.BLOCK](partial, m, bool(use_sum), d_out)
        d_out.copy_to_host(out[start:end])
        self.calls += 1

    def best_costs(
        self, arrays: Any, states: F64, T_base_cam: F64, pts: F32, hsv: F32, inv2s2: F32, radius: float, k: int,
        inv2c2: float,
    ) -> F64:
        """Each pair's best match cost (N, m) on the GPU: what the equality checks compare with
        ``_cpu_kernels.best_costs``."""
        _check_k(k, self._kernels.K_MAX)
        dmap = self.device_map(arrays)
        n, m = states.shape[1], pts.shape[0]
        costs = self._kernels.KERNELS[dmap.kind][2]
        d_out = self.cuda.device_array((n, m), np.float64)
        if n * m:
            costs[self._blocks(n * m), self._kernels.BLOCK](
                *dmap.arrays, self._poses(states, T_base_cam, 0, n, SerialExecutor()), self.cuda.to_device(pts),
                self.cuda.to_device(hsv), self.cuda.to_device(inv2s2), float(radius), int(k), float(inv2c2), d_out)
        return d_out.copy_to_host()  # type: ignore[no-any-return]


def _check_k(k: int, k_max: int) -> None:
    if not 1 <= k <= k_max:
        raise ConfigError(f"k: the GPU correction keeps 1..{k_max} neighbours, got {k}")
