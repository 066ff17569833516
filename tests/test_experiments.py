"""The paper's virtual experiments (§4.3): each hypothesis's direction, checked on our model.

Where the model does not reproduce a direction the test stays, marked ``xfail(strict=True)`` with the
physics: it runs every time and turns red the day the model starts to reproduce it (see the issue note).
"""

import numpy as np
import pytest

from fingerexo_cli.experiments import list_experiments, run_experiment

NAMES = ("weak_fdsi", "weak_fdsi_excitation", "hypertonicity", "imbalance", "contracture", "recovery")


@pytest.fixture(scope="module")
def results():
    return {name: run_experiment(name) for name in NAMES}


def test_every_experiment_is_shipped():
    assert set(NAMES) <= set(list_experiments())


def test_every_variant_ran_to_the_end(results):
    for name, result in results.items():
        for row in result.rows:
            assert row["status"] == "ok", (name, row["variant"], row["reason"])


def _only(result):
    return result.comparison[0]


@pytest.mark.xfail(strict=True, reason="our healthy CMC solution uses FDSI only passively (activation ~0): "
                   "halving F0 halves its passive pull against the extension, so the extensors (TE) need less, "
                   "not more; muscle force does fall (Eq. 7 < 0)")
def test_i_weak_fdsi_dystrophy_lowers_muscle_force_and_raises_exotendon_force(results):
    c = _only(results["weak_fdsi"])
    assert c["eq7_muscle_force_change_N"] < 0 and c["eq7_exotendon_force_change_N"] > 0


def test_i_weak_fdsi_dystrophy_lowers_fdsi_and_average_muscle_force(results):
    c = _only(results["weak_fdsi"])
    assert c["delta_force_N_FDSI"] < 0 and c["eq7_muscle_force_change_N"] < 0


@pytest.mark.xfail(strict=True, reason="FDSI's excitation never reaches 0.05 in the healthy solution, so the "
                   "bound is never active and the variant equals healthy (the table reports no_op)")
def test_i_weak_fdsi_excitation_lowers_muscle_force_and_raises_exotendon_force(results):
    c = _only(results["weak_fdsi_excitation"])
    assert c["eq7_muscle_force_change_N"] < 0 and c["eq7_exotendon_force_change_N"] > 0


def test_bounds_that_never_bind_are_reported_as_no_ops(results):
    assert _only(results["weak_fdsi_excitation"])["no_op"]
    imbalance = _only(results["imbalance"])
    assert not imbalance["no_op"] and imbalance["bound_active_frac"] > 0.5


def test_ii_hypertonicity_raises_muscle_excitation_and_force(results):
    c = _only(results["hypertonicity"])
    assert c["eq8_muscle_excitation_change"] > 0 and c["eq7_muscle_force_change_N"] > 0
    assert results["hypertonicity"].holds


def test_iii_imbalance_raises_joint_rms_error(results):
    c = _only(results["imbalance"])
    healthy = np.mean([c[f"eq9_rms_deg_{j}_healthy"] for j in ("mcp", "pip", "dip")])
    assert c["eq9_rms_deg_mean"] > 2 * healthy
    assert results["imbalance"].holds


def test_iv_contracture_raises_fdsi_force_most_at_start_and_end(results):
    c = _only(results["contracture"])
    assert c["delta_force_N_FDSI"] > 0 and c["fdsi_ends_minus_middle_N"] > 0
    assert results["contracture"].holds


@pytest.mark.xfail(strict=True, reason="the finger muscles' excitations stay below 0.15 in the healthy "
                   "solution (exotendons are stronger and so cheaper in Eq. 3): both recovery bounds are "
                   "no-ops and give the same active force")
def test_v_more_recovery_gives_more_active_muscle_force(results):
    rows = {c["variant"]: c for c in results["recovery"].comparison}
    assert rows["recovery_85"]["active_muscle_force_N"] > rows["recovery_15"]["active_muscle_force_N"]


def test_experiment_cli_writes_variant_table_and_rejects_unknown_names(tmp_path):
    import pandas as pd
    from typer.testing import CliRunner

    from fingerexo_cli.cli import app

    runner = CliRunner()
    result = runner.invoke(app, ["experiment", "hypertonicity", "--out", str(tmp_path / "h")])
    assert result.exit_code == 0, result.output
    table = pd.read_parquet(tmp_path / "h" / "metrics.parquet")
    assert list(table["variant"]) == ["healthy", "hypertonicity"]
    assert {"rms_deg_mcp", "mean_force_N_FDSI", "mean_excitation_TE", "status"} <= set(table.columns)
    assert (tmp_path / "h" / "comparison.parquet").is_file()
    bad = runner.invoke(app, ["experiment", "no_such_thing", "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "no_such_thing" in bad.output and "allowed" in bad.output
    assert not (tmp_path / "x").exists()
    listed = runner.invoke(app, ["experiment", "--list"])
    assert listed.exit_code == 0 and "weak_fdsi" in listed.output
