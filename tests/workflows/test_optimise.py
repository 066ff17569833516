"""fingerexo optimize: the optimiser improves on its first evaluation, every evaluation is one row after
an interrupted and resumed run, and bad YAML is one line naming file and field (exit 2)."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.errors import SpecError
from fingerexo_cli.workflows.optimise import evaluate_row, load_optimization, run_optimization
from tests.conftest import CONFIGS

runner = CliRunner()
VARIABLES = ["joints.mcp.stiffness_scale", "misalignment_mm"]


def tiny(folder, n_trials=10, **edits):
    body = {"trial": str(CONFIGS / "healthy.yaml"), "overrides": ["trajectory.duration_s=0.5"],
            "variables": {"joints.mcp.stiffness_scale": {"low": 0.5, "high": 3},
                          "misalignment_mm": {"low": 0, "high": 10}},
            "objective": {"terms": {"mean_force_N_TE": 1.0}},
            "constraints": [{"metric": "reserve_ratio", "max": 0.05}],
            "n_trials": n_trials, "seed": 0, "n_startup_trials": 4}
    body.update(edits)
    path = folder / "opt.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def test_improves_on_first_evaluation_and_resumes_without_repeats(tmp_path):
    config, out = tiny(tmp_path, n_trials=6), tmp_path / "out"
    first = run_optimization(config, out, executor="serial", progress=False)
    assert first.n_run == 6 and not first.interrupted
    six = pd.read_parquet(out / "metrics.parquet")
    assert list(six["eval"]) == list(range(6))

    seen = []                               # interrupted after 2 more evaluations of a 10-evaluation budget
    stopped = run_optimization(config, out, executor="serial", progress=False, resume=True, n_trials=10,
                               on_row=seen.append, should_stop=lambda: len(seen) >= 2)
    assert stopped.interrupted and len(pd.read_parquet(out / "metrics.parquet")) == 8

    done = run_optimization(config, out, executor="serial", progress=False, resume=True, n_trials=10)
    assert done.n_previous == 8 and done.n_run == 2 and not done.interrupted
    table = pd.read_parquet(out / "metrics.parquet")
    assert len(table) == 10 and table["case_id"].is_unique and list(table["eval"]) == list(range(10))
    for column in ("case_id", *VARIABLES, "objective", "score", "feasible", "mean_force_N_TE", "reserve_ratio"):
        pd.testing.assert_series_equal(table[column][:6], six[column], check_names=True)
    assert (table["status"] == "ok").all() and table["feasible"].all()
    assert table["objective"].min() < table["objective"][0]
    assert done.best["objective"] == table["objective"].min()


def test_cli_prints_best_design(tmp_path):
    config, out = tiny(tmp_path, n_trials=4), tmp_path / "out"
    result = runner.invoke(app, ["optimize", str(config), "--out", str(out), "--workers", "2"])
    assert result.exit_code == 0, result.output
    assert "best design" in result.output and "misalignment_mm" in result.output
    assert len(pd.read_parquet(out / "metrics.parquet")) == 4


def test_infeasible_candidates_get_the_penalty(tmp_path):
    spec = load_optimization(tiny(tmp_path, constraints=[{"metric": "reserve_ratio", "max": 1e-9}])).spec
    row = evaluate_row(spec, {"status": "ok", "mean_force_N_TE": 5.0, "reserve_ratio": 1e-4})
    assert not row["feasible"] and row["score"] > spec.penalty
    assert evaluate_row(spec, {"status": "infeasible", "mean_force_N_TE": 5.0,
                               "reserve_ratio": 0.0})["score"] >= spec.penalty
    ok = evaluate_row(spec, {"status": "ok", "mean_force_N_TE": 5.0, "reserve_ratio": 0.0})
    assert ok["feasible"] and ok["score"] == 5.0


def test_a_reserve_limited_candidate_is_infeasible_unless_the_user_opts_in(tmp_path):
    """reserve_limited (the reserves, not the actuators, tracked) is not ok: the candidate is infeasible;
    require_ok: false (or a higher cmc.max_reserve_ratio on the trial) accepts it."""
    metrics = {"status": "reserve_limited", "mean_force_N_TE": 5.0, "reserve_ratio": 0.0}
    strict = load_optimization(tiny(tmp_path)).spec
    assert not evaluate_row(strict, metrics)["feasible"]
    lenient = load_optimization(tiny(tmp_path, require_ok=False)).spec
    assert evaluate_row(lenient, metrics)["feasible"]


@pytest.mark.parametrize("edits, field", [
    ({"colour": "red"}, "colour"),
    ({"variables": {"k3": {"low": 900, "high": 300}}}, "variables.k3"),
    ({"objective": {"terms": {"nonsense_metric": 1.0}}}, "objective.terms.nonsense_metric"),
    ({"constraints": [{"metric": "reserve_rati", "max": 1}]}, "constraints.0.metric"),
    ({"variables": {"k3": {"low": -5, "high": 300}}}, "k3"),
    ({"objective": {"terms": {"mean_force_N_TE": 1.0}, "priors": {"k3": {"mean": 500, "sd": 100, "source": "x"}}}},
     "objective.priors"),
    ({"objective": {"terms": {"mean_force_N_TE": 1.0},
                    "priors": {"misalignment_mm": {"mean": 5, "sd": 0, "source": "x"}}}},
     "objective.priors.misalignment_mm.sd"),
])
def test_bad_yaml_is_one_line_with_file_and_field(tmp_path, edits, field):
    config, out = tiny(tmp_path, **edits), tmp_path / "out"
    with pytest.raises(SpecError):
        load_optimization(config)
    result = runner.invoke(app, ["optimize", str(config), "--out", str(out)])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert str(config) in lines[0] and field in lines[0], lines[0]
    assert not out.exists()


def test_resume_refuses_a_different_problem(tmp_path):
    config, out = tiny(tmp_path, n_trials=2), tmp_path / "out"
    run_optimization(config, out, executor="serial", progress=False)
    other = tiny(tmp_path, n_trials=4, objective={"terms": {"joint_reaction_N": 1.0}})
    with pytest.raises(SpecError, match="objective"):
        run_optimization(other, out, executor="serial", progress=False, resume=True)


def test_compass_search_moves_each_variable_and_halves_after_a_round_without_gain():
    from fingerexo_cli.config.optimise import OptimizeSpec
    from fingerexo_cli.workflows.optimise import CompassSearch

    spec = OptimizeSpec.model_validate({
        "trial": {}, "objective": {"terms": {"x": 1.0}}, "n_trials": 10, "refine_fraction": 0.5,
        "variables": {"k1": {"low": 0, "high": 100}, "k2": {"low": 0, "high": 10, "step": 1}}})
    compass = CompassSearch(spec)
    best = {"k1": 95.0, "k2": 5.0, "score": 1.0}
    first_round = [compass.next(best) for _ in range(4)]
    assert first_round == [{"k1": 100.0, "k2": 5.0}, {"k1": 85.0, "k2": 5.0},   # clipped at the bound
                           {"k1": 95.0, "k2": 6.0}, {"k1": 95.0, "k2": 4.0}]    # snapped to the step
    compass.next(best)                     # no improvement in that round: steps halve
    assert compass.step == {"k1": 5.0, "k2": 0.5}


def test_corners_initial_design_evaluates_every_corner_and_the_centre_first(tmp_path):
    config = tiny(tmp_path, n_trials=6, initial_design="corners")
    summary = run_optimization(config, tmp_path / "out", executor="serial", progress=False)
    rows = pd.DataFrame(summary.rows).sort_values("eval")
    first = {(r["joints.mcp.stiffness_scale"], r["misalignment_mm"]) for _, r in rows.head(5).iterrows()}
    assert first == {(0.5, 0.0), (0.5, 10.0), (3.0, 0.0), (3.0, 10.0), (1.75, 5.0)}
    assert len(rows) == 6 and summary.best["score"] == rows["score"].min()


def test_a_prior_holds_a_value_the_objective_does_not_identify_near_its_centre(tmp_path):
    """An objective blind to misalignment (its only term has weight 0) plus a prior on it (2 +- 0.5 mm):
    the sampler's best design sits near the prior's centre, and every row's prior term is
    ((x - mean) / sd)^2 of its own value."""
    priors = {"misalignment_mm": {"mean": 2.0, "sd": 0.5, "source": "test"}}
    config = tiny(tmp_path, n_trials=12, objective={"terms": {"mean_force_N_TE": 0.0}, "priors": priors})
    summary = run_optimization(config, tmp_path / "out", workers=1, executor="serial", progress=False)
    rows = pd.read_parquet(summary.out_dir / "metrics.parquet")
    expected = ((rows["misalignment_mm"] - 2.0) / 0.5) ** 2
    pd.testing.assert_series_equal(rows["prior_term"], expected, check_names=False)
    pd.testing.assert_series_equal(rows["objective"], expected, check_names=False)
    best = rows[rows["feasible"]].sort_values("score").iloc[0]
    assert abs(best["misalignment_mm"] - 2.0) < abs(rows["misalignment_mm"] - 2.0).median()


def test_cmaes_starts_at_the_priors_centres_and_is_deterministic_for_its_seed(tmp_path):
    """sampler: cmaes (Optuna's CMA-ES) draws its first generation about the priors' centres (the box's
    centre for a variable without one), and a seeded run repeats itself exactly."""
    from fingerexo_cli.workflows.optimise import cmaes_start

    priors = {"misalignment_mm": {"mean": 2.0, "sd": 0.5, "source": "test"}}
    config = tiny(tmp_path, n_trials=6, sampler="cmaes",
                  objective={"terms": {"mean_force_N_TE": 0.0}, "priors": priors})
    assert cmaes_start(load_optimization(config).spec) == {"joints.mcp.stiffness_scale": 1.75, "misalignment_mm": 2.0}
    runs = [pd.read_parquet(run_optimization(config, tmp_path / f"out{k}", workers=1, executor="serial",
                                             progress=False).out_dir / "metrics.parquet") for k in (0, 1)]
    same = ["eval", "case_id", "joints.mcp.stiffness_scale", "misalignment_mm", "objective", "score", "mean_force_N_TE"]
    pd.testing.assert_frame_equal(runs[0][same], runs[1][same])
    # about the start: the first generation's misalignment nearer 2 mm than the box's centre (5 mm) is
    assert (abs(runs[0]["misalignment_mm"] - 2.0) < 3.0).mean() >= 0.5
