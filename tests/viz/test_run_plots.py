"""The figures of a run folder (rgbd-mcl plot) and the thread-scaling figure."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

pytest.importorskip("matplotlib")

from rgbd_mcl.cli import main
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.pipeline.results import RunWriter, new_run_folder, write_json
from rgbd_mcl.pipeline.run import run
from rgbd_mcl.pipeline.snapshots import ParticleSnapshots
from rgbd_mcl.viz.run_plots import RunData, plot_run
from rgbd_mcl.viz.scaling import plot_thread_scaling
from tests.builders import T_BC, K, route
from tests.pipeline.test_filter_state import CONFIG, steps_of


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, room_map: ColorPointMap):
    poses = route(6)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    folder = new_run_folder(tmp_path_factory.mktemp("runs"))
    with RunWriter(folder) as writer, ParticleSnapshots(folder / "particles.npz", every=2) as snaps:
        records = run(loc, steps_of(poses), writer.write, [snaps])
    write_json(folder / "summary.json", {"source": "room", "state": "planar", "mode": "tracking"})
    return folder, records, poses


def test_run_data_reads_back_what_the_run_wrote(run_dir) -> None:
    folder, records, poses = run_dir
    data = RunData(folder)
    np.testing.assert_allclose(data.T, np.stack([r.T_map_base for r in records]), atol=1e-6)
    np.testing.assert_allclose(data.gt, poses, atol=1e-6)  # ground truth matched to each iteration
    np.testing.assert_allclose(data.cov, np.stack([r.estimate.covariance for r in records]))
    np.testing.assert_allclose(data.ess, [r.estimate.ess for r in records])
    assert [s.iteration for s in data.snapshots] == [0, 2, 4, 5]  # 4: every and converged


def test_plot_command_writes_both_figures(run_dir, room_map, capsys, tmp_path) -> None:
    folder, _, _ = run_dir
    from rgbd_mcl.map.io import write_ply

    write_ply(tmp_path / "map.ply", room_map)
    assert main(["plot", str(folder), "--map", str(tmp_path / "map.ply"), "--out", str(tmp_path / "png")]) == 0
    assert "topdown.png" in capsys.readouterr().out
    for name in ("topdown.png", "errors.png"):
        with Image.open(tmp_path / "png" / name) as im:
            assert im.format == "PNG" and im.size[0] >= 1000
    assert plot_run(folder)[0] == folder / "topdown.png"  # without a map: no background, still a figure


def test_a_map_the_summary_names_that_is_gone_is_said(run_dir, tmp_path) -> None:
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(run_dir[0], folder)
    write_json(folder / "summary.json", {"source": "room", "state": "planar", "inputs": {"map": "/moved/map.ply"}})
    with pytest.warns(UserWarning, match="the run's map /moved/map.ply is not there; drawn without a map"):
        plot_run(folder)  # the figure came out without its map and nothing said why


def test_a_source_path_that_is_not_utf8_is_drawn_in_the_titles(run_dir, tmp_path) -> None:
    """A recording in a folder whose name has bytes that are not UTF-8 (b"d\\xff": Python holds it as
    "d\\udcff"): its summary's source went into the titles as it was, which matplotlib cannot draw."""
    import os
    import shutil

    folder = tmp_path / os.fsdecode(b"run\xfe")
    shutil.copytree(run_dir[0], folder)
    write_json(folder / "summary.json", {"source": os.fsdecode(b"/data/d\xff"), "state": "planar"})
    paths = plot_run(folder)
    assert [p.name for p in paths] == ["topdown.png", "errors.png"] and all(p.stat().st_size > 0 for p in paths)


def test_plot_command_on_a_folder_that_is_no_run(tmp_path, capsys) -> None:
    assert main(["plot", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "latest")]) == 2  # said "not a run folder (no iterations.jsonl)"
    assert f"{tmp_path / 'latest'}: no such folder" in capsys.readouterr().err


def test_a_run_killed_where_no_handler_runs_is_said(run_dir, tmp_path, capsys) -> None:
    """kill -9 or the out-of-memory killer: the summary says "running" for good, and plot drew it as if
    it had ended. Its process is now named in the summary, so a reader tells it from a run still going."""
    import shutil
    import subprocess
    import sys

    from rgbd_mcl.pipeline.results import running_status

    folder = tmp_path / "run"
    shutil.copytree(run_dir[0], folder)
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                          check=True)
    status = running_status()
    write_json(folder / "summary.json", {**status, "source": "room", "state": "planar"})
    with pytest.warns(UserWarning, match=f"still running \\(process {status['process']['pid']}\\); drawn from the 6 poses"):
        RunData(folder)
    status["process"]["pid"] = int(gone.stdout)
    write_json(folder / "summary.json", {**status, "source": "room", "state": "planar"})
    assert main(["plot", str(folder), "--out", str(tmp_path / "png")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [(f"rgbd-mcl: warning: {folder}: its process ({int(gone.stdout)}) is gone without writing how "
                    "the run ended: killed (kill -9, the out-of-memory killer) or the machine went down; drawn "
                    "from the 6 poses its files hold")], err
    import warnings

    for other in ({"host": "elsewhere"}, {"pid": "1"}):  # another machine's, or not a pid: nothing to say
        write_json(folder / "summary.json", {"status": "running", "process": {**status["process"], **other}})
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            RunData(folder)


def test_version(capsys) -> None:
    assert main(["--version"]) == 0 and capsys.readouterr().out.startswith("rgbd-mcl 0.")


def test_thread_scaling_ticks_are_plain_numbers(tmp_path, monkeypatch) -> None:
    import matplotlib.figure

    records = [{"particles": n, "points": 300, "strategy": s, "threads": t, "mean_ms": ms * n / 100}
               for n in (100, 1000) for s, t, ms in [("serial", 1, 20.0), ("pool", 1, 21.0), ("pool", 2, 11.0),
                                                     ("scipy baseline", 1, 900.0)]]
    saved = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, path, **kw: saved.append(fig))
    plot_thread_scaling(records, tmp_path / "s.png")
    ax = saved[0].axes[0]
    assert ax.get_yscale() == "log"
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert labels and all("10^" not in x and "times" not in x for x in labels), labels
    assert saved[0].get_size_inches()[0] >= 10


def test_a_run_folders_files_are_read_within_the_memory_budget(run_dir) -> None:
    # iterations.jsonl and summary.json were read whole, however large: 300,000 lines took 1.6 GB
    from rgbd_mcl import _limits
    from rgbd_mcl.errors import ConfigError

    folder, _, _ = run_dir
    size = (folder / "iterations.jsonl").stat().st_size
    _limits.set_memory_budget(size - 1)
    try:
        with pytest.raises(ConfigError, match=r"iterations.jsonl: cannot read it: larger than the memory budget"):
            RunData(folder)
    finally:
        _limits.set_memory_budget(None)
    assert len(RunData(folder).T) == 6
