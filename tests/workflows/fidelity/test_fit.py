"""Eq. (2) path optimisation: recovery of known path-point offsets, the shipped reference set (FDPI at
MCP/PIP/DIP and FDSI at MCP, as the paper fitted), and the optimised model in the healthy CMC trial."""

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.workflows.fidelity.workflow import fit_moment_arms
from tests.conftest import CONFIGS, MODELS

runner = CliRunner()
# Known offsets (mm, body frame) within eps = 3 mm, pointing away from the wraps so every site stays outside.
OFFSETS_MM = {"FDPI_P2": (0.5, -1.0, 0.6), "FDPI_P4": (0.0, 0.8, -0.6), "FDPI_P6": (0.3, -0.7, -0.5),
              "FDPI_P8": (0.0, 0.6, -0.8)}


@pytest.fixture(scope="module")
def recovery(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recovery")
    truth = runner.invoke(app, ["moment-arms", str(MODELS / "finger_exo.xml"), "--out", str(folder / "truth")])
    assert truth.exit_code == 0, truth.output
    spec = mujoco.MjSpec.from_file(str(MODELS / "finger_exo.xml"))
    for name, offset in OFFSETS_MM.items():
        spec.site(name).pos = np.array(spec.site(name).pos) + np.array(offset) / 1000
    (folder / "perturbed.xml").write_text(spec.to_xml())
    config = folder / "fit.yaml"
    config.write_text(f"model: {folder / 'perturbed.xml'}\ndata: [{folder / 'truth' / 'moment_arms.csv'}]\n"
                      "muscles: {FDPI: {joints: [mcp, pip, dip]}}\ntarget: points\n")
    return fit_moment_arms(config, folder / "fit")


def test_recovery_brings_rmse_below_0p1_mm(recovery):
    for row in recovery.summary:
        assert row["rmse_before_mm"] > 0.3, row          # the perturbation is visible in the data
        assert row["rmse_after_mm"] < 0.1, row


def test_recovery_well_determined_directions_come_back_within_0p5_mm(recovery, capsys):
    report = recovery.report
    names = [p["name"] for p in report["parameters"]]
    change = np.array([p["change_mm"] for p in report["parameters"]])
    truth = np.zeros(len(names))                          # X_true - X0 = -offset
    for site, offset in OFFSETS_MM.items():
        for axis, value in zip("xyz", offset):
            truth[names.index(f"{site}.pos.{axis}")] = -value
    cond = report["conditioning"]["after"]
    s = np.array(cond["singular_values"])
    v = np.array(cond["right_singular_vectors"])
    assert cond["parameter_names"] == names
    well = s >= cond["well_determined_rel_threshold"] * s[0]
    assert well.sum() == cond["n_well_determined"] >= 6
    error = v @ (change - truth)
    with capsys.disabled():
        print(f"\nrecovery: {well.sum()} of {len(s)} directions well determined (s >= {s[well][-1]:.2f}, "
              f"s_max {s[0]:.2f} mm/mm); max error along them {np.abs(error[well]).max():.3f} mm, "
              f"max error in a single coordinate {np.abs(change - truth).max():.2f} mm")
    assert np.all(np.abs(error[well]) <= 0.5)
    assert s[-1] < 1e-2 * s[0]                            # and the poorly determined ones are reported as such


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    out = tmp_path_factory.mktemp("shipped")
    result = runner.invoke(app, ["fit-moment-arms", str(CONFIGS / "moment_arms.yaml"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return result.output, out, json.loads((out / "report.json").read_text())


def test_shipped_fit_halves_the_rmse_and_respects_every_bound(shipped, capsys):
    output, out, report = shipped
    fitted = {(m, j): e for m, entry in report["muscles"].items() for j, e in entry["joints"].items()}
    assert set(fitted) == {("FDPI", "mcp"), ("FDPI", "pip"), ("FDPI", "dip"), ("FDSI", "mcp")}
    with capsys.disabled():
        print("\nshipped fit (MyoHand-derived curves), RMSE before -> after (mm):",
              ", ".join(f"{m} {j} {e['rmse_before_mm']:.2f} -> {e['rmse_after_mm']:.2f}"
                        for (m, j), e in fitted.items()))
    for key, entry in fitted.items():
        assert entry["rmse_after_mm"] <= 0.5 * entry["rmse_before_mm"], key
    for p in report["parameters"]:
        assert abs(p["change_mm"]) <= p["bound_mm"][1] + 1e-9, p["name"]
        assert p["after_m"] - p["before_m"] == pytest.approx(p["change_mm"] / 1000, abs=1e-12)
    radii = [p for p in report["parameters"] if p["kind"] == "geom_radius"]
    assert radii and all(p["bound_mm"][1] == pytest.approx(300 * p["before_m"]) for p in radii)  # 30 %
    assert report["bounds_respected"] and report["clearance_respected"]
    assert report["wrap_clearance_mm"]["min_after"] >= report["wrap_clearance_mm"]["lower_bound"] - 1e-3
    assert report["saved_model_max_moment_arm_diff_mm"] < 1e-3
    assert len(report["checks"]) == 5
    assert len(report["conditioning"]["after"]["singular_values"]) == len(report["parameters"])
    for name in ("data_fits.png", "moment_arms_before_after.png", "paths_before_after.png", "finger_exo_fitted.xml"):
        assert (out / name).stat().st_size > 1000, name


def test_fit_run_time_is_printed_and_under_two_minutes(shipped):
    output, _, report = shipped
    match = re.search(r"fit run time: ([0-9.]+) s", output)
    assert match, output
    assert float(match.group(1)) <= 120.0
    assert report["run_time_s"] <= 120.0


def test_optimised_model_runs_the_healthy_trial_within_core_bounds(shipped, capsys):
    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.sim.trial import run_trial

    _, out, report = shipped
    optimised = Path(report["optimised_model"])
    assert optimised.parent == out and optimised.name != "finger_exo.xml"
    metrics = run_trial(load_trial(CONFIGS / "healthy.yaml", [f"model={optimised}"]), want_series=False).metrics
    with capsys.disabled():
        print("\noptimised model, healthy trial: " + ", ".join(
            f"{k} {metrics[k]:.3g}" for k in ("rms_deg_mcp", "rms_deg_pip", "rms_deg_dip", "reserve_ratio")))
    assert metrics["status"] == "ok", metrics.get("reason")
    for joint in ("mcp", "pip"):
        assert metrics[f"rms_deg_{joint}"] <= 2.5, joint
    assert metrics["reserve_ratio"] <= 0.1


def test_optimised_model_tracks_dip_within_the_core_bound(shipped):
    """The fit moves FDPI's path (its DIP moment arm); the optimised model still tracks DIP within the
    2.5 deg bound (it did not, 2.85 deg, with MuJoCo's soft default stops and no armature, where the
    default tracked DIP at 2.39 deg; now 1.73)."""
    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.sim.trial import run_trial

    _, _, report = shipped
    metrics = run_trial(load_trial(CONFIGS / "healthy.yaml", [f"model={report['optimised_model']}"]),
                        want_series=False).metrics
    assert metrics["rms_deg_dip"] <= 2.5
