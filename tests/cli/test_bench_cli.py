import argparse
import json

import numpy as np
import pytest
from PIL import Image

from rgbd_mcl.cli import main
from rgbd_mcl.cli.bench import strategy_list, thread_list
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.sim import build_apartment, localization_route, world
from rgbd_mcl.sim.mapping import CachedMap


@pytest.fixture
def small_world(monkeypatch):
    """The real apartment, route and camera with a small random map over the route's floor, so the
    commands run without building (or finding cached) the full map."""
    poses = localization_route(build_apartment(0)).poses
    rng = np.random.default_rng(0)
    lo, hi = poses[:, :2].min(axis=0) - 1.0, poses[:, :2].max(axis=0) + 1.0
    xyz = np.c_[rng.uniform(lo, hi, (20_000, 2)), rng.uniform(0.0, 2.5, 20_000)]
    point_map = ColorPointMap.from_rgb(xyz, rng.integers(0, 255, (20_000, 3), dtype=np.uint8))
    monkeypatch.setattr(world, "apartment_map_cached", lambda *a, **k: CachedMap(point_map, None, False))


def test_bench_threads_writes_json_and_the_figure(small_world, tmp_path, capsys):
    out = tmp_path / "bench"
    argv = ["bench", "threads", "--iterations", "5", "--threads", "1,2", "--particles", "20", "--points", "20",
            "--baseline-iterations", "2", "--warmup", "1", "--out", str(out)]
    assert main(argv) == 0
    records = json.loads((out / "threads.json").read_text())
    assert len(records) == 2 + 1 + 3 * 2
    assert {r["strategy"] for r in records} == {"scipy-baseline", "serial", "create-join", "pool", "prange"}
    assert all(r["particles"] == 20 and r["points"] == 20 and r["speedup"] > 0 for r in records)
    assert Image.open(out / "threads.png").format == "PNG"
    config = json.loads((out / "config.json").read_text())
    assert config["threads"] == [1, 2] and config["args"]["iterations"] == 5
    text = capsys.readouterr().out
    assert "median" in text and "back to baseline" in text and "create-join: up to" in text


def test_bench_realtime_reports_each_rate(small_world, tmp_path, capsys):
    out = tmp_path / "rt"
    argv = ["bench", "realtime", "--rate", "30,100", "--frames", "6", "--particles", "20", "--min-points", "10",
            "--max-points", "30", "--out", str(out)]
    assert main(argv) == 0
    results = json.loads((out / "realtime.json").read_text())
    assert [r["mode"] for r in results] == ["unconstrained", "30 Hz", "100 Hz", "fixed 10 points"]
    assert all(r["iterations"] == 6 for r in results)
    assert "30 Hz" in capsys.readouterr().out


def test_thread_arguments_are_a_list_or_a_maximum():
    assert thread_list("4") == [1, 2, 3, 4]
    assert thread_list("1,2,8") == [1, 2, 8]
    assert thread_list("3,") == [3]
    # an empty item was dropped and a repeated one run twice: "1,,2" ran T = 1, 2 as if nothing were wrong
    for text in ("1,,2", ",2", "2,2", "2,02"):
        with pytest.raises(argparse.ArgumentTypeError, match="each once"):
            thread_list(text)
    with pytest.raises(argparse.ArgumentTypeError, match="each once"):
        strategy_list("pool,pool")


def test_too_many_threads_is_a_clean_error(small_world, tmp_path, capsys):
    assert main(["bench", "threads", "--threads", "17", "--out", str(tmp_path)]) == 2
    assert "threads" in capsys.readouterr().err


def test_the_rows_file_is_made_new_then_rewritten(tmp_path) -> None:
    """bench's --json is checked new at the start and rewritten after every cell: the first write leaves
    a file that appeared at its name meanwhile as it is; later ones replace the rows written before."""
    from rgbd_mcl.cli.bench import write_rows
    from rgbd_mcl.errors import ConfigError

    taken = tmp_path / "taken.json"
    taken.write_text("the user's\n")
    with pytest.raises(ConfigError, match="appeared while this ran"):
        write_rows(taken, [{"cell": 1}])
    assert taken.read_text() == "the user's\n" and json.loads((tmp_path / "taken-2.json").read_text()) == [{"cell": 1}]
    rows = tmp_path / "rows.json"
    write_rows(rows, [{"cell": 1}])
    write_rows(rows, [{"cell": 1}, {"cell": 2}])
    assert json.loads(rows.read_text()) == [{"cell": 1}, {"cell": 2}]
