"""rgbd_mcl._limits: the memory budget a user sets is the one used, or refused by name."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rgbd_mcl import _limits
from rgbd_mcl.cli import main


def test_the_environment_budget_is_read_in_bytes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RGBD_MCL_MEMORY_BUDGET", "1.5G")
    assert _limits.environment_budget() == 3 << 29
    assert _limits.memory_budget() == 3 << 29
    monkeypatch.setenv("RGBD_MCL_MEMORY_BUDGET", "")
    assert _limits.environment_budget() is None


def test_a_commands_memory_budget_ends_with_it(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    # in one process (tests, notebooks), one command's 40K budget was every later command's
    before = _limits.memory_budget()
    assert main(["--memory-budget", "40K", "eval", str(tmp_path / "a.txt"), str(tmp_path / "b.txt")]) == 2
    capsys.readouterr()
    assert _limits.memory_budget() == before


@pytest.mark.parametrize("value", ["lots", "-2G", "0", "1e400", "12Q", "1_5G", "inf", " ", "1025G"])
def test_a_malformed_environment_budget_is_refused_by_the_command_by_name(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    monkeypatch.setattr(_limits, "total_memory", lambda: 1 << 40)  # a 1 TiB machine: 1025G is beyond it
    monkeypatch.setenv("RGBD_MCL_MEMORY_BUDGET", value)
    with pytest.raises(ValueError, match="RGBD_MCL_MEMORY_BUDGET"):
        _limits.environment_budget()
    assert main(["eval", "no-such-estimate.txt", "no-such-reference.txt"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rgbd-mcl: error: $RGBD_MCL_MEMORY_BUDGET:"), err
    assert repr(value) in err[0]


def test_a_budget_beyond_the_machines_memory_is_refused(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # a budget the machine cannot hold lets an input swap it to a standstill before the budget refuses it
    monkeypatch.setattr(_limits, "total_memory", lambda: 8 << 30)
    assert _limits.parse_size("8G") == 8 << 30
    assert main(["--memory-budget", "9G", "eval", "no-such-estimate.txt", "no-such-reference.txt"]) == 2
    assert "argument --memory-budget: expected at most this machine's memory (8.0G), got '9G'" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["abc", "0", "-1", "1.5", "3_0", "", " 2", "100000"])
def test_a_malformed_numba_thread_count_is_refused_by_the_command_by_name(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    """numba printed a traceback for "abc" and ran on its default; "0" was an internal error at the first
    parallel loop (`--strategy prange`)."""
    monkeypatch.setenv("NUMBA_NUM_THREADS", value)
    assert main(["eval", "no-such-estimate.txt", "no-such-reference.txt"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rgbd-mcl: error: $NUMBA_NUM_THREADS: expected a whole number"), err
    assert repr(value) in err[0]
    monkeypatch.setenv("NUMBA_NUM_THREADS", "2")
    _limits.check_thread_environment()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(["NUMBA_NUM_THREADS", "RGBD_MCL_MEMORY_BUDGET"]),
       value=st.one_of(st.text(st.characters(exclude_characters="\x00", exclude_categories=("Cs",)), max_size=12),
                       st.integers(-10, 10**20).map(str), st.floats().map(str),
                       st.integers(0, 6000).map(lambda n: "1" * n)))
def test_any_value_of_the_variables_the_command_reads_is_taken_or_refused_by_name(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], name: str, value: str
) -> None:
    with monkeypatch.context() as m:  # one example's variable must not stay for the next
        m.setenv(name, value)
        assert main(["eval", "no-such-estimate.txt", "no-such-reference.txt"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rgbd-mcl: error: ") and len(err[0]) < 200, err
    assert f"${name}:" in err[0] or "no-such-estimate.txt" in err[0], err  # 5,000 digits: Python's int limit
