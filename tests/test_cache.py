"""rgbd_mcl._cache: a compile cache that cannot be written is said, not left to cost a minute a run."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from rgbd_mcl import _cache


def cache_problem(tmp_path: Path, **env: str) -> str:
    """``cache_problem`` in a fresh interpreter (configuring numba's cache is done once, on import)."""
    clean = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "RGBD_MCL_CACHE")}
    code = "import rgbd_mcl._cache as c; print(c.cache_problem)"
    return subprocess.run([sys.executable, "-c", code], env={**clean, **env}, capture_output=True, text=True,
                          check=True, cwd=tmp_path).stdout.strip()


def test_a_writable_cache_is_no_problem(tmp_path: Path) -> None:
    assert cache_problem(tmp_path, RGBD_MCL_CACHE=str(tmp_path / "cache")) == "None"


def test_an_unwritable_numba_cache_dir_is_said(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")  # a folder below a file cannot be made, even by root
    said = cache_problem(tmp_path, NUMBA_CACHE_DIR=str(blocker / "numba"))
    assert said.startswith(f"NUMBA_CACHE_DIR {blocker / 'numba'} cannot be written") and "every run" in said


def test_an_unwritable_cache_root_falls_back_and_says_where(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    said = cache_problem(tmp_path, RGBD_MCL_CACHE=str(blocker / "cache"))
    assert said.startswith(str(blocker / "cache")) and "kept in" in said and "RGBD_MCL_CACHE" in said


def test_the_problem_is_a_warning_where_a_command_compiles(monkeypatch: pytest.MonkeyPatch, capsys) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(_cache, "cache_problem", "NUMBA_CACHE_DIR /x cannot be written")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _cache.announce_compilation("localize")
    assert [str(w.message) for w in caught] == ["NUMBA_CACHE_DIR /x cannot be written"]
    capsys.readouterr()


def test_the_kernel_cache_is_keyed_on_the_kernel_modules_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every private module keyed it: a change to the memory limits or the file writer threw away every
    compiled kernel, and the next run spent a minute compiling them again."""
    package = tmp_path / "pkg"
    (package / "mcl").mkdir(parents=True)
    (package / "_cache.py").write_text("")
    (package / "mcl" / "_kernels.py").write_text("import numba as nb\n\n@nb.njit\ndef f(x):\n    return x\n")
    (package / "_limits.py").write_text('"""numba reads NUMBA_NUM_THREADS; import numba elsewhere."""\n')
    monkeypatch.setattr(_cache, "__file__", str(package / "_cache.py"))

    def key() -> str:
        _cache.kernel_source_hash.cache_clear()
        return _cache.kernel_source_hash()

    first = key()
    (package / "_limits.py").write_text("LIMIT = 2\n")
    assert key() == first
    (package / "mcl" / "_kernels.py").write_text("import numba as nb\n\n@nb.njit\ndef f(x):\n    return x + 1\n")
    assert key() != first
    _cache.kernel_source_hash.cache_clear()


@pytest.mark.parametrize("value, said", [("1", True), (" 1", True), ("0", False), ("", False)])
def test_kernels_run_as_python_is_said(value: str, said: bool, monkeypatch: pytest.MonkeyPatch, capsys) -> None:  # type: ignore[no-untyped-def]
    """NUMBA_DISABLE_JIT=1: the quick sim export's localize (7 s at 20 particles, compiled) ran past 5 minutes without a word."""
    from rgbd_mcl.cli import main

    monkeypatch.setenv("NUMBA_DISABLE_JIT", value)
    assert main(["eval", "no-such-estimate.txt", "no-such-reference.txt"]) == 2
    err = capsys.readouterr().err
    assert ("rgbd-mcl: warning: NUMBA_DISABLE_JIT is set: the kernels run as plain Python" in err) is said, err
