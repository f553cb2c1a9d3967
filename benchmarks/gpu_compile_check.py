"""Compile the GPU correction's kernels to PTX without a GPU: a check that they type and lower for the
real CUDA target (the simulator runs them as Python, so it cannot catch a typing difference).

    python -m venv /tmp/cuda && /tmp/cuda/bin/pip install numba numpy scipy 'numba-cuda[cu12]>=0.30'
    PYTHONPATH=src /tmp/cuda/bin/python benchmarks/gpu_compile_check.py [--cc 9.0]

Prints, per kernel, the PTX size and how many FMA and round-to-nearest float32 multiplies it holds:
the FMAs come from libdevice's exp/log and the grid's conservative cell pruning, never from a distance
or a match cost (those use the ``__f*_rn`` intrinsics, which CUDA does not contract).
"""

from __future__ import annotations

import argparse
import types


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cc", default="9.0", help="compute capability to compile for (default 9.0, H100)")
    cc = tuple(int(v) for v in p.parse_args().cc.split("."))
    from numba import cuda
    from numba import types as t
    from numba.cuda import dispatcher

    # device functions ask the current device for its compute capability; there is none here
    dispatcher.get_current_device = lambda: types.SimpleNamespace(compute_capability=cc)
    from rgbd_mcl.gpu import _kernels

    f32, f64, i64, i32, u8 = t.float32[::1], t.float64[::1], t.int64[::1], t.int32[::1], t.uint8[::1]
    m64, m32 = t.float64[:, ::1], t.float32[:, ::1]
    maps = (f32, f32, i64, f64, i64, i32, i32, u8, i64)  # correction.host_layout's arrays
    obs = (m64, m32, m32, f32, t.float64, t.int64, t.float64)  # poses, points, hsv, inv2s2, radius, k, inv2c2
    for kind, (terms, finish, costs) in _kernels.KERNELS.items():
        for name, kernel, sig in (
            ("terms", terms, (*maps, *obs, t.float64, t.boolean, t.int64, t.int64, m64)),
            ("finish", finish, (m64, t.int64, t.boolean, f64)),
            ("costs", costs, (*maps, *obs, m64)),
        ):
            ptx, _ = cuda.compile_ptx(kernel.py_func, sig, cc=cc)
            print(f"{kind:6s} {name:6s} sm_{cc[0]}{cc[1]}: {len(ptx):7d} chars, {ptx.count('fma.rn'):3d} fma, "
                  f"{ptx.count('mul.rn.f32'):3d} mul.rn.f32")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
