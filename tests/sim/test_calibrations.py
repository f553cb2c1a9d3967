"""The simulated robot's shipped calibration (rgbd_mcl.sim.calibrations): what each file holds, that
``demo`` runs on it and ``sim export`` hands it on, and that it is what makes the simulator's covariance
as wide as its errors."""

from __future__ import annotations

import json

import pytest
import yaml

from rgbd_mcl.cli import build_parser, main
from rgbd_mcl.cli.demo import robot_model
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.pipeline.config import localizer_config_from_file
from rgbd_mcl.sim.calibrations import SEED, STATES, calibration_file


@pytest.mark.parametrize("slip", [False, True])
@pytest.mark.parametrize("state", STATES)
def test_each_shipped_file_configures_its_state_and_names_the_export_it_read(state: str, slip: bool) -> None:
    path = calibration_file(state, slip)
    config = localizer_config_from_file(path).filter
    assert config.state == state
    assert config.covariance_scale != FilterConfig().covariance_scale  # a calibration, not the defaults
    record = yaml.safe_load(path.read_text())["calibration"]
    assert record["recording"] == f"sim-export-seed{SEED}" + ("-slip" if slip else "")
    assert f"--config {path.name}" in path.read_text().splitlines()[1]  # the header names the file as shipped
    # its colour noise is the first from which every global start found the robot on that export
    search = record["search"]
    assert search["checked"] and search["sigma_color"] == round(config.sensor.sigma_color, 4)
    last = search["starts"][-1]
    assert last["every_start"] and len(last["found_after"]) == 10 and max(last["found_after"]) <= 50
    assert not any(tried["every_start"] for tried in search["starts"][:-1])


def test_the_demo_reports_a_covariance_as_wide_as_its_errors(tmp_path, capsys) -> None:
    """Under the generic defaults (a real camera's) every estimate lies inside its 2-sigma ellipse: the
    covariance is several times too wide. The simulated robot's calibration brings the NEES to the state's
    dimension (3) within the 0.5x-2x band."""
    summaries = {}
    for name, extra in (("simulated robot", []), ("generic", ["--generic-model"])):
        out = tmp_path / name.replace(" ", "-")
        assert main(["demo", "--quick", "--out", str(out), "-q", "--no-plots", *extra]) == 0
        summaries[name] = json.loads((out / "latest" / "summary.json").read_text())
        assert ("model: the simulated robot's calibration" in capsys.readouterr().out) == (name != "generic")
    ours, generic = summaries["simulated robot"], summaries["generic"]
    assert ours["inputs"]["model"] == "simulated robot" and generic["inputs"]["model"] == "generic"
    assert ours["config"]["covariance_scale"] == localizer_config_from_file(
        calibration_file("planar")).filter.covariance_scale
    assert 1.5 <= ours["nees_mean"] <= 6.0, ours["nees_mean"]
    assert ours["covariance_2sigma_fraction"] < 0.95
    assert ours["ate_rmse_m"] < 0.01
    assert generic["nees_mean"] < 1.0 and generic["covariance_2sigma_fraction"] > 0.95


@pytest.mark.parametrize("options, calibrated", [
    ([], True), (["--global"], True), (["--generic-model"], False), (["--global", "--generic-model"], False),
    (["--kidnap"], False), (["--recovery"], False)])
def test_recoveries_keep_the_generic_model(options: list[str], calibrated: bool) -> None:
    """The search check chose the file's colour noise for global starts (before it, 3 of 10 settled on a
    look-alike place); a recovery's re-initialisation it does not cover (rgbd_mcl.cli.demo.robot_model)."""
    args = build_parser().parse_args(["demo", *options])
    assert robot_model(args) == (calibration_file("planar") if calibrated else None)


def test_sim_export_hands_on_the_calibration_of_its_wheels_only_where_it_was_made(tmp_path, capsys) -> None:
    for name, extra in (("clean", []), ("slip", ["--slip"])):
        folder = tmp_path / name
        assert main(["sim", "export", str(folder), "--frames", "3", "--stride", "8", *extra]) == 0
        for state in STATES:
            written = folder / f"calibration-{state}.yaml"
            assert written.read_bytes() == calibration_file(state, slip=name == "slip").read_bytes()
        assert f"--config {folder}/calibration-planar.yaml" in capsys.readouterr().out  # the `next:` line
    for i, extra in enumerate((["--odometry-noise", "2"], ["--voxel", "0.05"], ["--no-map"])):  # another robot or map
        folder = tmp_path / f"other{i}"
        assert main(["sim", "export", str(folder), "--frames", "3", "--stride", "8", *extra]) == 0
        assert not list(folder.glob("calibration-*.yaml")) and "--config" not in capsys.readouterr().out
