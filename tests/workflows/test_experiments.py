"""The paper's virtual experiments (§4.3): each hypothesis's direction, checked on our model.

On the default patient (the plausible ensemble's central member, models/README.md) hypotheses (iii)-(v)
go the paper's way; (i) and (ii) do not, in every member of the ensemble, for a reason of this finger's
physics that the tests below assert instead: its flexors work passively (the calibrated wrist, 45 deg
extended, stretches them; FDSI's mean excitation is 0.0004 for 7.1 N) while its extensors and the
device's cables do the active work. The paper's own directions are strict xfails in
tests/workflows/test_reproduce.py.
"""

import numpy as np
import pytest

from fingerexo_cli.workflows.experiments import list_experiments, run_experiment

NAMES = ("weak_fdsi", "weak_fdsi_excitation", "hypertonicity", "imbalance", "contracture", "recovery")


@pytest.fixture(scope="module")
def results():
    return {name: run_experiment(name) for name in NAMES}


def test_every_experiment_is_shipped():
    assert set(NAMES) <= set(list_experiments())


BOUNDING = {"weak_fdsi_excitation", "imbalance", "recovery"}     # pathologies that bound excitations


def test_every_variant_ran_to_the_end(results):
    """Every trial ran its whole motion. Only where a pathology bounds the excitations may the reserves
    carry more than 10 % of the joint torque, which the trial then reports as 'reserve_limited' with the
    share, instead of 'ok'. The one exception, reported: imbalance (flexors forced to >= 0.8 at 2.6x the
    prior F0) drives the finger through its flexion stops at 0.9-1.0 s (PIP 154 deg against a 120 deg
    stop: MuJoCo's soft joint limit lets through (1 - d) ~ 5-10 % of the unconstrained acceleration,
    ~5e5 rad/s^2 for a 1e-6 kg m^2 phalanx under 0.5 N m) and its error passes even the lifted 360 deg
    guard at 1.31 s; it is recorded 'infeasible' with that reason, and hypothesis (iii) is judged on the
    RMS errors up to then."""
    for name, result in results.items():
        healthy = result.rows[0]
        for row in result.rows:
            if name == "imbalance" and row["variant"] == "imbalance" and row["status"] == "infeasible":
                assert "tracking error" in row["reason"] and "exceeds 360 deg" in row["reason"], row["reason"]
                continue
            allowed = ("ok", "reserve_limited") if name in BOUNDING and row["variant"] != "healthy" else ("ok",)
            assert row["status"] in allowed, (name, row["variant"], row["reason"])
            assert row["sim_s"] == pytest.approx(healthy["sim_s"]), (name, row["variant"])
            if row["status"] == "reserve_limited":
                assert row["reserve_ratio"] > 0.1 and "reserves carry" in row["reason"]


def _only(result):
    return result.comparison[0]


def test_i_weak_fdsi_dystrophy_lowers_fdsi_force_and_with_it_the_extension_the_device_supplies(results):
    """Paper §4.3.1: muscles -25.38 %, exotendons +4.12 % (Eq. 7). Here FDSI's force is passive: halved F0
    halves it (FDSI and the muscles' mean fall), and the extension TE supplies against it falls with it, so
    the exotendons' mean falls too (measured -37 % and -47 %); the verdict follows the numbers."""
    c = _only(results["weak_fdsi"])
    assert c["delta_force_N_FDSI"] < 0 and c["eq7_muscle_force_change_N"] < 0
    assert c["delta_force_N_TE"] < 0 and c["eq7_exotendon_force_change_N"] < 0
    assert not results["weak_fdsi"].holds


def test_i_weak_fdsi_excitation_cap_that_never_binds_changes_nothing(results):
    """Paper §4.3.1: u_FDSI <= 0.05. The default patient's FDSI never reaches that excitation in the healthy
    motion (it works passively), so the cap never binds: the experiment reports a no-op and every force
    is the healthy one (a bound that is never active cannot change the QP's solution)."""
    c = _only(results["weak_fdsi_excitation"])
    assert c["bound_active_frac"] == 0.0 and c["no_op"]
    assert c["eq7_muscle_force_change_N"] == pytest.approx(0.0, abs=1e-9)
    assert c["eq7_exotendon_force_change_N"] == pytest.approx(0.0, abs=1e-9)


def test_a_bound_that_never_binds_is_reported_as_a_no_op():
    from fingerexo_cli.workflows.experiments import compare

    names = ("FDSI", "FDPI", "EDCI", "EIP", "TFD", "TFP", "TE")
    healthy = {"status": "ok", **{f"{k}_{n}": 1.0 for n in names
                                  for k in ("mean_force_N", "mean_active_force_N", "mean_excitation")},
               **{f"rms_deg_{j}": 1.0 for j in ("mcp", "pip", "dip")}}
    never = compare(healthy, {**healthy, "bound_active_frac_FDSI": 0.0}, ("FDSI",))
    binds = compare(healthy, {**healthy, "bound_active_frac_FDSI": 0.3}, ("FDSI",))
    assert never["no_op"] and not binds["no_op"] and binds["bound_active_frac"] == 0.3


def test_imbalance_bounds_bind_most_of_the_trial(results):
    imbalance = _only(results["imbalance"])
    assert not imbalance["no_op"] and imbalance["bound_active_frac"] > 0.5


def test_ii_hypertonicity_on_a_finger_the_device_flexes_lowers_the_excitation(results):
    """Paper §4.3.2: excitation +99.99 %, muscle force +32.93 %. The joint springs rest near extension; doubled,
    they pull the flexed finger towards extension, which on the default patient its active muscles (the
    extensors) supply while the device's cables flex it: less excitation (measured -7 %)."""
    c = _only(results["hypertonicity"])
    assert c["eq8_muscle_excitation_change"] < 0
    assert not results["hypertonicity"].holds


def test_iii_imbalance_raises_joint_rms_error(results):
    c = _only(results["imbalance"])
    healthy = np.mean([c[f"eq9_rms_deg_{j}_healthy"] for j in ("mcp", "pip", "dip")])
    assert c["eq9_rms_deg_mean"] > 2 * healthy
    assert results["imbalance"].holds


def test_iv_contracture_raises_fdsi_force_most_at_start_and_end(results):
    c = _only(results["contracture"])
    assert c["delta_force_N_FDSI"] > 0 and c["fdsi_ends_minus_middle_N"] > 0
    assert results["contracture"].holds


def test_v_more_recovery_gives_more_active_muscle_force(results):
    """Paper §4.3.5: more active muscle force at 85 % than at 15 % recovery. The 15 % bound binds; the
    85 % one does not (the healthy solution's finger-muscle excitations stay below 0.85: 85 % recovery
    is the healthy finger here)."""
    rows = {c["variant"]: c for c in results["recovery"].comparison}
    assert rows["recovery_15"]["bound_active_frac"] > 0 and not rows["recovery_15"]["no_op"]
    assert rows["recovery_85"]["active_muscle_force_N"] > rows["recovery_15"]["active_muscle_force_N"]
    assert results["recovery"].holds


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
