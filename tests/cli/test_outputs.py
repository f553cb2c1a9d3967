"""What a run's outputs say when they cannot be written (rgbd_mcl.cli.outputs)."""

from __future__ import annotations

import argparse
import errno
from pathlib import Path

import pytest

from rgbd_mcl.cli import outputs
from rgbd_mcl.errors import os_error_message


def test_a_figure_error_that_names_no_file_is_said_without_a_none(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """An OSError from inside the plotting library (no filename) was worded "(None: Input/output error)"."""
    pytest.importorskip("matplotlib")
    from rgbd_mcl.viz import run_plots

    def failing(run_dir: Path, point_map: object = None) -> list[Path]:
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(run_plots, "plot_run", failing)
    with pytest.warns(UserWarning) as caught:
        written = outputs.write_plots(argparse.Namespace(no_plots=False), tmp_path)
    (warning,) = caught
    assert written == []
    assert str(warning.message).startswith("the run's figures were not written (Input/output error); ")


@pytest.mark.parametrize(("error", "expected"), [
    (OSError(errno.ENOSPC, "No space left on device", "/r/topdown.png"), "/r/topdown.png: No space left on device"),
    (OSError(errno.EXDEV, "Invalid cross-device link", "/a", None, "/b"), "/a: /b: Invalid cross-device link"),
    (OSError(errno.EIO, "Input/output error"), "Input/output error"),
    (OSError("a library's\nown words"), "a library's own words"),
    (OSError(), "OSError"),
])
def test_an_os_error_is_one_line_naming_its_files(error: OSError, expected: str) -> None:
    assert os_error_message(error) == expected
