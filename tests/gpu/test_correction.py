"""The GPU correction against the CPU kernels, on numba's CUDA simulator (no GPU needed).

NUMBA_ENABLE_CUDASIM is read when numba is imported, and this process has imported numba already, so
the cases run once in a subprocess (tests/gpu/sim_cases.py, 15-30 s) and the tests read its results.

Tolerances: best match costs are compared bit for bit (the kernels round every operation as the CPU
does, with no FMA contraction). Log-likelihoods get rtol 1e-12: on a GPU exp and log come from
libdevice, not libm (an ulp or two apart), and particles with many lanes sum their terms in another
association; 1e-12 is far above those (~1e-15 per term), while a squared distance rounded otherwise
(planted: summed in another order, an ulp of float32) already moves them past it. On the simulator they
come out equal.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.gpu.correction import host_layout, lanes_for
from rgbd_mcl.map.index import build_index
from rgbd_mcl.parallel import make_executor
from tests.gpu.sim_cases import CASES, small_map

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    out = tmp_path_factory.mktemp("gpu") / "cases.npz"
    env = {**os.environ, "NUMBA_ENABLE_CUDASIM": "1"}
    done = subprocess.run([sys.executable, "-m", "tests.gpu.sim_cases", str(out)], check=False, cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    with np.load(out) as data:
        return dict(data)


@pytest.mark.parametrize("case", CASES)
def test_best_match_costs_are_bit_identical_to_the_cpu_kernel(sim: dict[str, np.ndarray], case: str) -> None:
    cpu, gpu = sim[f"{case}/cpu_costs"], sim[f"{case}/gpu_costs"]
    found = np.isfinite(cpu)
    assert 0.5 < found.mean() < 1.0, "the case should have pairs with and without a neighbour"
    np.testing.assert_array_equal(gpu, cpu)


@pytest.mark.parametrize("case", CASES)
def test_log_likelihoods_match_the_cpu_kernel(sim: dict[str, np.ndarray], case: str) -> None:
    cpu, gpu = sim[f"{case}/cpu"], sim[f"{case}/gpu"]
    assert np.all(np.isfinite(cpu)) and np.ptp(cpu) > 0.1  # particles told apart
    np.testing.assert_allclose(gpu, cpu, rtol=1e-12, atol=0)


@pytest.mark.parametrize("run", ["cuda1", "cuda2"])
def test_a_filter_on_the_cuda_executor_follows_the_serial_one(sim: dict[str, np.ndarray], run: str) -> None:
    assert sim[f"filter/{run}/device_calls"] == 2  # both corrections ran on the (simulated) device
    # rank-based resampling: the states depend on the weights' order only, so they come out equal
    np.testing.assert_array_equal(sim[f"filter/{run}/states"], sim["filter/serial1/states"])
    reference = sim["filter/serial1/point_ll"]
    assert np.ptp(reference) > 0.01
    np.testing.assert_allclose(sim[f"filter/{run}/point_ll"], reference, rtol=1e-12)


def test_the_lanes_depend_on_the_sizes_only() -> None:
    assert lanes_for(8, 20) == 20  # few particles: one lane per point
    assert lanes_for(1_000_000, 500) == 1  # many: each thread sums its particle's points in order
    assert lanes_for(10_000, 500) == 27
    assert lanes_for(5, 0) == 1


def test_the_octree_is_refused_with_a_message() -> None:
    octree = build_index("octree", small_map(), 0.08)
    with pytest.raises(ConfigError, match="grid and lookup indexes, not 'octree'"):
        host_layout(octree.kernel_arrays())


def test_the_cuda_strategy_without_a_gpu_names_the_extra() -> None:
    from numba import config, cuda

    if config.ENABLE_CUDASIM or cuda.is_available():
        pytest.skip("a GPU (or the simulator) is present")
    with pytest.raises(ConfigError, match=r"strategy cuda: no CUDA GPU.*gpu extra.*NUMBA_ENABLE_CUDASIM"):
        make_executor("cuda")


def test_demo_with_the_cuda_strategy_fails_in_one_line_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from numba import config, cuda

    if config.ENABLE_CUDASIM or cuda.is_available():
        pytest.skip("a GPU (or the simulator) is present")
    from rgbd_mcl.cli import main

    assert main(["demo", "--strategy", "cuda", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rgbd-mcl: error: strategy cuda") and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_demo_refuses_cuda_with_the_octree_before_any_work(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    from rgbd_mcl.cli import main

    argv = ["demo", "--strategy", "cuda", "--index", "octree", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert "not 'octree'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
