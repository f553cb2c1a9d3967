"""Run folders damaged as a crash, a disk or a hand leaves them: ``plot`` either draws or refuses with the
package's own error, never another exception."""

from __future__ import annotations

import json
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("matplotlib")

from rgbd_mcl.errors import RgbdMclError
from rgbd_mcl.viz.run_plots import plot_run
from tests.viz.test_run_plots import run_dir  # noqa: F401 - the fixture

values = st.one_of(st.none(), st.booleans(), st.integers(-5, 10**6), st.floats(), st.text(max_size=5),
                   st.lists(st.floats(), max_size=40), st.dictionaries(st.text(max_size=3), st.integers(), max_size=3))
FILES = ["iterations.jsonl", "summary.json", "trajectory.txt", "groundtruth.txt", "odometry.txt", "particles.npz"]


def damage(folder, name, how, at, value, key):
    path = folder / name
    data = path.read_bytes()
    cut = int(at * len(data))
    if how == "truncate":
        path.write_bytes(data[:cut])
    elif how == "flip":
        path.write_bytes(data[:cut] + bytes([data[cut] ^ 0x55]) + data[cut + 1:] if data[cut:] else data)
    elif how == "value" and name == "summary.json":
        summary = json.loads(data)
        keys = sorted({*summary, "nees_mean", "nees_dof", "inputs", "config", "converged_iteration", "ate_rmse_m"})
        summary[keys[key % len(keys)]] = value
        path.write_text(json.dumps(summary))
    elif how == "value" and name == "iterations.jsonl":
        lines = data.decode().splitlines()
        i = min(int(at * len(lines)), len(lines) - 1)
        record = json.loads(lines[i])
        if isinstance(record, dict) and record:
            record[sorted(record)[key % len(record)]] = value
        lines[i] = json.dumps(record)
        path.write_text("\n".join(lines) + "\n")
    elif how == "replace":
        path.write_text(json.dumps(value))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(FILES), how=st.sampled_from(["truncate", "flip", "value", "replace"]),
       at=st.floats(0, 0.999), value=values, key=st.integers(0, 50))
def test_a_damaged_run_folder_is_plotted_or_refused(run_dir, tmp_path_factory, name, how, at, value, key):  # noqa: F811
    folder = tmp_path_factory.mktemp("damaged") / "run"
    shutil.copytree(run_dir[0], folder)
    damage(folder, name, how, at, value, key)
    try:
        plot_run(folder, out=folder)
    except RgbdMclError as e:
        assert "\n" not in str(e)
