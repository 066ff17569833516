"""fingerexo sensitivity: Morris indices rank a parameter that matters above one that does not."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.errors import SpecError
from fingerexo_cli.workflows.sensitivity import load_sensitivity, run_sensitivity
from tests.conftest import CONFIGS

runner = CliRunner()


def cheap(folder, **edits):
    body = {"trial": str(CONFIGS / "healthy.yaml"), "overrides": ["trajectory.duration_s=0.5"],
            "parameters": {"joints.mcp.stiffness_scale": {"low": 0.5, "high": 5},
                           "joints.dip.damping_scale": {"low": 0.5, "high": 2}},
            "metrics": ["mean_force_N_TE"], "trajectories": 2, "seed": 0}
    body.update(edits)
    path = folder / "sens.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def test_ranks_the_parameter_that_matters_first(tmp_path):
    out = tmp_path / "out"
    summary = run_sensitivity(cheap(tmp_path), out, executor="serial", progress=False)
    indices = pd.read_csv(out / "indices.csv").set_index("parameter")
    assert indices.loc["joints.mcp.stiffness_scale", "rank"] == 1
    # measured mu*: 0.48 against 0.16 on the plausible default (x 3.0; x 6.9 on the earlier default)
    assert indices.loc["joints.mcp.stiffness_scale", "mu_star"] > 2 * indices.loc["joints.dip.damping_scale", "mu_star"]
    table = pd.read_parquet(out / "metrics.parquet")
    assert len(table) == summary.n_points == 6 and (table["status"] == "ok").all()
    assert {"point", "trajectory", "case_id", "joints.mcp.stiffness_scale", "mean_force_N_TE"} <= set(table.columns)


def test_cli_prints_ranking(tmp_path):
    out = tmp_path / "out"
    result = runner.invoke(app, ["sensitivity", str(cheap(tmp_path)), "--out", str(out), "--workers", "2"])
    assert result.exit_code == 0, result.output
    assert "Morris" in result.output and (out / "indices.csv").is_file()


@pytest.mark.parametrize("edits, field", [
    ({"r": 3}, "r"),
    ({"parameters": {"joints.pip.stiffness_scale": {"low": 2, "high": 0.5}}}, "parameters.joints.pip.stiffness_scale"),
    ({"metrics": ["no_such_metric"]}, "metrics.0"),
    ({"parameters": {"muscles.NOPE.f0_scale": {"low": 0.5, "high": 1.5}}}, "muscles"),
])
def test_bad_yaml_is_one_line_with_file_and_field(tmp_path, edits, field):
    config, out = cheap(tmp_path, **edits), tmp_path / "out"
    with pytest.raises(SpecError):
        load_sensitivity(config)
    result = runner.invoke(app, ["sensitivity", str(config), "--out", str(out)])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert str(config) in lines[0] and field in lines[0], lines[0]
    assert not out.exists()


def test_no_usable_trajectory_gives_no_rank(tmp_path):
    """Every point failed: mu* is NaN for every parameter, and so is its rank (not 1, 2 by list order)."""
    import numpy as np

    from fingerexo_cli.workflows.sensitivity import morris_indices

    plan = load_sensitivity(cheap(tmp_path))
    indices = morris_indices(plan, [{"status": "infeasible"}] * len(plan.points))
    assert indices["mu_star"].isna().all() and indices["rank"].isna().all()
    assert (indices["n_trajectories"] == 0).all()
    assert np.isnan(indices["rank"]).sum() == len(plan.problem["names"])
