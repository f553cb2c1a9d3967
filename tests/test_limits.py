"""rgbd_mcl._limits: the memory budget a user sets is the one used, or refused by name."""

from __future__ import annotations

import pytest

from rgbd_mcl import _limits
from rgbd_mcl.cli import main


def test_the_environment_budget_is_read_in_bytes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RGBD_MCL_MEMORY_BUDGET", "1.5G")
    assert _limits.environment_budget() == 3 << 29
    assert _limits.memory_budget() == 3 << 29
    monkeypatch.setenv("RGBD_MCL_MEMORY_BUDGET", " ")
    assert _limits.environment_budget() is None


@pytest.mark.parametrize("value", ["lots", "-2G", "0", "1e400", "12Q", "1_5G", "inf"])
def test_a_malformed_environment_budget_is_refused_by_the_command_by_name(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    monkeypatch.setenv("RGBD_MCL_MEMORY_BUDGET", value)
    with pytest.raises(ValueError, match="RGBD_MCL_MEMORY_BUDGET"):
        _limits.environment_budget()
    assert main(["eval", "no-such-estimate.txt", "no-such-reference.txt"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rgbd-mcl: error: $RGBD_MCL_MEMORY_BUDGET:"), err
    assert repr(value) in err[0]
