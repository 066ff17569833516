"""The calibration ensemble: the near-optimal set thinned by farthest-point sampling, regenerated from its
config, every member meeting the calibration's constraints; and the ensemble scorecard's verdicts."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.errors import SpecError
from fingerexo_cli.workflows.ensemble import generate_ensemble, load_ensemble, member_design, select_members
from fingerexo_cli.workflows.optimise import load_optimization
from fingerexo_cli.workflows.reproduce import Finding, ensemble_findings
from tests.conftest import CONFIGS, MODELS, REPO

SHIPPED_TABLE = MODELS / "ensemble_plausible.csv"
SHIPPED_RUN = REPO / "data" / "calibrate_plausible"
runner = CliRunner()


def _rows():
    """Six feasible evaluations on a line plus one infeasible and one far from optimal."""
    return pd.DataFrame({
        "eval": range(8),
        "design.a": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 9.0, 2.5],
        "design.b": [0.0] * 8,
        "score": [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 50.0, 0.5],
        "feasible": [True] * 7 + [False],
    })


def test_members_are_the_near_optimal_set_thinned_farthest_point_first():
    table = select_members(_rows(), {"design.a": 1.0, "design.b": 1.0}, members=3, margin=3.0)
    # near-optimal: score <= 1 + 3 among the feasible (eval 7 is infeasible, eval 6 far from the best)
    assert list(table["eval"]) == [0, 5, 2]          # the best, the farthest from it, then the gap's middle
    assert table["central"].sum() == 1 and table.loc[table["central"], "eval"].item() == 2
    assert list(table["member"]) == [0, 1, 2]
    again = select_members(_rows(), {"design.a": 1.0, "design.b": 1.0}, members=3, margin=3.0)
    pd.testing.assert_frame_equal(table, again)


def test_scaling_by_the_prior_sd_decides_what_is_far():
    rows = pd.DataFrame({"eval": range(3), "design.a": [0.0, 1.0, 0.0], "design.b": [0.0, 0.0, 5.0],
                         "score": [1.0, 1.1, 1.2], "feasible": [True] * 3})
    wide_b = select_members(rows, {"design.a": 1.0, "design.b": 100.0}, members=2, margin=1.0)
    wide_a = select_members(rows, {"design.a": 0.01, "design.b": 1.0}, members=2, margin=1.0)
    assert list(wide_b["eval"]) == [0, 1] and list(wide_a["eval"]) == [0, 1]
    narrow_b = select_members(rows, {"design.a": 1.0, "design.b": 1.0}, members=2, margin=1.0)
    assert list(narrow_b["eval"]) == [0, 2]


SHIPPED = [("ensemble_plausible.yaml", "ensemble_plausible.csv", "calibrate_plausible", "calibrate_plausible.yaml"),
           ("ensemble_plausible_rocking.yaml", "ensemble_plausible_rocking.csv", "calibrate_plausible_rocking",
            "calibrate_plausible_rocking.yaml")]


@pytest.mark.parametrize("config, table_name, run, _", SHIPPED, ids=["strapped", "rocking"])
def test_the_shipped_ensemble_regenerates_from_its_config_and_its_calibration_run(tmp_path, config, table_name, run, _):
    table = generate_ensemble(CONFIGS / config, tmp_path / "out", from_run=REPO / "data" / run)
    shipped = pd.read_csv(MODELS / table_name)
    regenerated = pd.read_csv(tmp_path / "out" / "ensemble.csv")
    pd.testing.assert_frame_equal(regenerated, shipped)
    assert len(table) == 8 and table["central"].sum() == 1


@pytest.mark.parametrize("_, table_name, __, calibration", SHIPPED, ids=["strapped", "rocking"])
def test_every_member_of_the_shipped_ensemble_meets_the_calibration_constraints(_, table_name, __, calibration):
    """Each member's model, regenerated from the table, run through the calibration's own trial: status ok
    and every constraint (tracking, reserves, the relaxed finger flexed in range, the device at zero
    command in range) met, with the metrics the table records."""
    from fingerexo_cli.batch.plan import trial_from_dict, trial_with
    from fingerexo_cli.sim.trial import run_trial

    plan = load_optimization(CONFIGS / calibration)
    table = pd.read_csv(MODELS / table_name)
    designs = {tuple(sorted(member_design(r, r["topology"]).as_dict().items())) for r in table.to_dict("records")}
    assert len(designs) == len(table) == 8                  # eight different fits
    for row in table.to_dict("records"):
        values = {k: row[k] for k in plan.spec.variables}
        trial = trial_from_dict(trial_with(plan.base_trial, values, plan.path, "variables"), plan.path, plan.path.parent)
        metrics = run_trial(trial, want_series=False).metrics
        assert metrics["status"] == "ok", metrics["reason"]
        for c in plan.spec.constraints:
            if c.max is not None:
                assert metrics[c.metric] <= c.max, (row["member"], c.metric)
            if c.min is not None:
                assert metrics[c.metric] >= c.min, (row["member"], c.metric)
        assert metrics["mean_muscle_force_N"] == pytest.approx(row["mean_muscle_force_N"], rel=1e-9)


def test_a_seeded_calibration_gives_the_same_ensemble_twice(tmp_path):
    calibration = tmp_path / "calibrate.yaml"
    calibration.write_text(yaml.safe_dump({
        "trial": str(CONFIGS / "healthy.yaml"), "overrides": ["trajectory.duration_s=0.3"],
        "variables": {"design.exotendon_f0_N": {"low": 40, "high": 120}, "design.pulley_scale": {"low": 0.8, "high": 1.2}},
        "objective": {"targets": {"mean_muscle_excitation": {"value": 0.05, "weight": 100}},
                      "priors": {"design.exotendon_f0_N": {"mean": 60, "sd": 20, "source": "test"},
                                 "design.pulley_scale": {"mean": 1.0, "sd": 0.1, "source": "test"}}},
        "constraints": [{"metric": "reserve_ratio", "max": 0.1}], "n_trials": 6, "n_startup_trials": 3, "seed": 1}))
    config = tmp_path / "ensemble.yaml"
    config.write_text(yaml.safe_dump({"calibration": "calibrate.yaml", "members": 3, "margin": 1e6}))
    tables = [generate_ensemble(config, tmp_path / f"run{k}", workers=1) for k in (0, 1)]
    pd.testing.assert_frame_equal(tables[0], tables[1])
    assert len(tables[0]) == 3


def test_an_ensemble_needs_a_calibration_with_priors(tmp_path):
    config = tmp_path / "ensemble.yaml"
    config.write_text(yaml.safe_dump({"calibration": str(CONFIGS / "calibrate_paper.yaml"), "members": 4}))
    with pytest.raises(SpecError, match="objective.priors"):
        load_ensemble(config)
    result = runner.invoke(app, ["ensemble", str(config), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert str(config) in result.output and "calibration" in result.output


def _finding(key, verdict, ours):
    return Finding(key, "4.2", key, "paper", ours, verdict)


def test_a_finding_holds_only_where_it_holds_in_every_member():
    members = [[_finding("a", "holds", "1.5 deg"), _finding("b", "holds", "2"), _finding("c", "departs", "-3"),
                _finding("t", "calibrated", "8.2")],
               [_finding("a", "holds", "1.1 deg"), _finding("b", "departs", "5"), _finding("c", "departs", "-1"),
                _finding("t", "calibrated", "8.3")]]
    out = {f.key: f for f in ensemble_findings(members, central=1)}
    assert (out["a"].verdict, out["a"].holds_in, out["a"].ensemble_size) == ("holds", 2, 2)
    assert (out["b"].verdict, out["b"].holds_in) == ("undetermined", 1)
    assert (out["c"].verdict, out["c"].holds_in) == ("departs", 0)
    assert out["t"].verdict == "calibrated"
    assert (out["a"].ours_min, out["a"].ours_max, out["a"].ours_central) == (1.1, 1.5, "1.1 deg")


def test_reproduce_ensemble_scores_every_finding_on_every_member(tmp_path):
    """Two members of the shipped ensemble, a 16-case stiffness study: each member's own scorecard is
    written, and the ensemble's says for each finding in how many of the two it holds, consistently with
    the members' verdicts."""
    import json

    table = tmp_path / "two.csv"
    pd.read_csv(SHIPPED_TABLE).iloc[[0, 3]].to_csv(table, index=False)
    study = tmp_path / "small_study.yaml"
    study.write_text(yaml.safe_dump({
        "trial": str(CONFIGS / "healthy.yaml"), "series": "none", "time_limit_s": 120,
        "sweep": {"design": "grid", "parameters": {"k1": [250, 750], "k2": [250, 750], "k3": [250, 1000],
                                                   "k4": [250, 1100]}}}))
    out = tmp_path / "run"
    result = runner.invoke(app, ["reproduce", "--ensemble", str(table), "--study", str(study), "--out", str(out),
                                 "--workers", "2"])
    assert result.exit_code == 0, result.output
    card = pd.read_csv(out / "scorecard.csv")
    members = [pd.read_csv(out / f"member_{k:02d}" / "scorecard.csv").set_index("key") for k in (0, 1)]
    assert set(card["ensemble_size"]) == {2}
    for row in card.to_dict("records"):
        verdicts = [m.loc[row["key"], "verdict"] for m in members]
        assert row["holds_in"] == sum(v == "holds" for v in verdicts), row["key"]
        if len(set(verdicts)) == 1 and verdicts[0] not in ("holds", "departs"):
            expected = verdicts[0]                   # a calibration target: calibrated / not met in both
        elif set(verdicts) <= {"calibrated", "not met"}:
            expected = "undetermined"
        else:
            expected = {2: "holds", 0: "departs"}.get(row["holds_in"], "undetermined")
        assert row["verdict"] == expected, row["key"]
    assert json.loads((out / "scorecard.json").read_text())["ensemble_size"] == 2
    assert "holds in" in result.output


def test_the_pretension_fitted_variant_regenerates_and_fits_a_pretension(tmp_path):
    """The variant that fits the cables' pretension (kept to show what it buys and costs): its table
    regenerates from its kept run, and its members carry a pretension where the default's carry none."""
    table = generate_ensemble(CONFIGS / "ensemble_plausible_pretension.yaml", tmp_path / "out",
                              from_run=REPO / "data" / "calibrate_plausible_pretension")
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "out" / "ensemble.csv"),
                                  pd.read_csv(MODELS / "ensemble_plausible_pretension.csv"))
    assert (table["design.exotendon_fpmax"] > 0.1).all()
    assert (pd.read_csv(SHIPPED_TABLE)["design.exotendon_fpmax"] == 0.0).all()


@pytest.mark.parametrize("edit, field", [({"set": {"design.nope": 1.0}}, "set.design.nope"),
                                         ({"set": {"design.exotendon_fpmax": 7.0}}, "set.design.exotendon_fpmax")])
def test_a_bad_set_in_an_ensemble_is_one_line(tmp_path, edit, field):
    config = tmp_path / "ensemble.yaml"
    config.write_text(yaml.safe_dump({"calibration": str(CONFIGS / "calibrate_plausible.yaml"), "members": 4, **edit}))
    result = runner.invoke(app, ["validate", str(config)])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert str(config) in result.output and field in result.output


@pytest.mark.parametrize("config, table_name, _, calibration", SHIPPED, ids=["strapped", "rocking"])
def test_the_default_model_is_the_shipped_ensembles_central_member(config, table_name, _, calibration):
    """The [CAL] values the model files are built from are the central member's (``fingerexo ensemble
    CONFIG --apply``), every design value the table holds, the cable pretension among them."""
    import json

    from fingerexo_cli.model import anatomy

    table = pd.read_csv(MODELS / table_name)
    central = table[table["central"]].iloc[0]
    entry = json.loads(anatomy.CALIBRATION_FILE.read_text())["topologies"][central["topology"]]
    assert entry["ensemble"] == f"configs/{config}" and entry["config"] == f"configs/{calibration}"
    assert entry["member"] == int(central["member"]) and entry["ensemble_size"] == len(table)
    expected = {c[len("design."):]: float(central[c]) for c in table.columns if c.startswith("design.")}
    assert entry["values"] == pytest.approx(expected, rel=1e-12)
    assert "exotendon_fpmax" in entry["values"]


def test_record_member_writes_the_central_member_and_a_what_if_is_refused(tmp_path):
    from fingerexo_cli.model.calibration import record_member

    table = pd.read_csv(SHIPPED_TABLE)
    target = tmp_path / "calibration.json"
    entry = record_member(table, "strapped", "configs/x.yaml", "configs/y.yaml", {"m": {"value": 1.0}}, target)
    central = table[table["central"]].iloc[0]
    assert entry["member"] == int(central["member"]) and entry["objective"] == central["objective"]
    import json
    assert json.loads(target.read_text())["topologies"]["strapped"]["values"] == entry["values"]
    with pytest.raises(SpecError, match="central member"):
        record_member(table.assign(central=False), "strapped", "configs/x.yaml", "configs/y.yaml", {}, target)
    what_if = tmp_path / "what_if.yaml"
    what_if.write_text(yaml.safe_dump({"calibration": str(CONFIGS / "calibrate_plausible.yaml"), "members": 4,
                                       "set": {"design.misalignment_mm": 2.0}}))
    result = runner.invoke(app, ["ensemble", str(what_if), "--apply", "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert "what-if" in result.output
