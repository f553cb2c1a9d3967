"""Property: whatever hostile arguments and files a subcommand is given, it answers with exit 0 or 2
(130 when interrupted), never a traceback, within a time bound and an address-space limit (a forked
child per example, tests/cli/_child.py). Runs that would do real work are steered to fail fast by an
unwritable --out, so every example ends in seconds."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

# loaded here, so each forked child starts with them instead of importing them again
import rgbd_mcl.cli.bench
import rgbd_mcl.map.io
import rgbd_mcl.pipeline.localize  # noqa: F401
from tests.cli._child import run_forked

VALUES = ["abc", "", "-1", "0", "nan", "inf", "-inf", "1e308", "4.5", "1000000000000", "-7", "true", "maybe",
          "1,2", "=", "\u2603", "0x10", "1e-300", "9" * 40]
ASSIGNMENTS = ["radius=abc", "sigma_color=0", "use_color=maybe", "radius=nan", "trans_per_m=-1", "k=1000",
               "outlier=1", "x", "a=1,,b", "effective_points=inf", "weighting=mean"]
NUMERIC = {
    "localize": ["--seed", "--particles", "--points", "--threads", "--max-depth", "--init-sigma", "--depth-scale"],
    "demo": ["--seed", "--particles", "--points", "--threads", "--iterations", "--kidnap", "--voxel",
             "--recovery-particles"],
    "map build": ["--voxel", "--stride", "--seed", "--depth-scale"],
    "eval": ["--max-dt", "--delta"],
    "odometry simulate": ["--seed", "--noise-scale", "--scale-translation", "--trans-m-per-m", "--drift-axis"],
    "bench threads": ["--particles", "--points", "--threads", "--iterations", "--warmup", "--rate"],
    "bench realtime": ["--particles", "--threads", "--frames", "--repeats", "--min-points", "--rate"],
}


@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("hostile")
    (root / "afile").write_text("x\n")
    (root / "dir").mkdir()
    os.mkfifo(root / "fifo")
    (root / "gt.txt").write_text("".join(f"{t}.0 {t * 0.1} 0 0 0 0 0 1\n" for t in range(1, 9)))
    (root / "zeroquat.txt").write_text("1.0 0 0 0 0 0 0 0\n")
    (root / "garbage.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\n"
                                       b"property float x\nend_header\n\x00\x01")
    (root / "garbage.pcd").write_bytes(b"VERSION 0.7\nFIELDS x\nSIZE 4\nTYPE F\nCOUNT 99999999\nPOINTS 3\n"
                                       b"DATA binary\n\x00")
    (root / "config.json").write_text('{"sensor": {"radius": [1]}, "motion": null}')
    (root / "binary").write_bytes(bytes(range(256)) * 4)
    return {name: str(root / name) for name in ("afile", "dir", "fifo", "gt.txt", "zeroquat.txt", "garbage.ply",
                                                 "garbage.pcd", "config.json", "binary")} | {
        "zero": "/dev/zero", "null-child": "/dev/null/x", "proc": "/proc/x", "nope": str(root / "nope"),
        "new-out": str(root / "out")}


def argv_strategy(paths: dict[str, str]) -> st.SearchStrategy[list[str]]:
    path = st.sampled_from(sorted(paths.values()))
    bad_out = st.sampled_from([paths["afile"], paths["null-child"], paths["proc"], paths["fifo"]])

    @st.composite
    def build(draw: st.DrawFn) -> list[str]:
        command = draw(st.sampled_from(sorted(NUMERIC)))
        argv = command.split()
        if command == "localize":
            argv += [draw(path), "--map", draw(path), "--out", draw(path)]
            for option in ("--odometry", "--config", "--json", "--groundtruth", "--intrinsics"):
                if draw(st.booleans()):
                    argv += [option, draw(path)]
            for option in ("--motion", "--sensor"):
                if draw(st.booleans()):
                    argv += [option, draw(st.sampled_from(ASSIGNMENTS))]
        elif command == "map build":
            argv += [draw(path), "-o", draw(path)]
        elif command == "eval":
            argv += [draw(path), draw(path)] + (["--json", draw(path)] if draw(st.booleans()) else [])
        elif command == "odometry simulate":
            argv += [draw(path), "-o", draw(path)]
        options = draw(st.lists(st.sampled_from(NUMERIC[command]), max_size=3, unique=True))
        for option in options:
            argv += [f"{option}={draw(st.sampled_from(VALUES))}"]
        if command in ("demo", "bench threads", "bench realtime"):
            argv += ["--out", draw(bad_out)]  # these would otherwise start a long run
        return argv

    return build()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_hostile_command_lines_end_in_one_clear_line(hostile: dict[str, str], data: st.DataObject) -> None:
    argv = data.draw(argv_strategy(hostile))
    result = run_forked(argv, seconds=30)
    assert result.code in (0, 2, 130), (argv, result)
    assert "Traceback" not in result.err, (argv, result.err)
    assert "out of memory" not in result.err, (argv, result.err)  # the address-space limit was hit
    if result.code == 2:
        assert any("error" in line for line in result.err.splitlines()), (argv, result.err)
