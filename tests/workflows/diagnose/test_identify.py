"""`diagnose` names the hidden effect: a representative part of the identification matrix (every
effect once, at its large magnitude and 0.2 deg noise, 6 s trials; a few at 1 deg and small
magnitude), no effect -> none, two effects -> both, indistinguishable effects -> reported as such.
The whole matrix (2 magnitudes x 2 noise levels x 11 effects, 10 s trials) is benchmarks/bench_diagnose.py."""

import json

import numpy as np
import pytest

from fingerexo_cli.model.effects import LIBRARY, EffectInstance
from fingerexo_cli.workflows.diagnose.identify import diagnose
from fingerexo_cli.workflows.diagnose.matrix import CASE_BY_NAME, CASES, CURVE_TOLERANCE, GAP_SHRINK, rig_model, run_matrix_case
from fingerexo_cli.io.measured import write_measured
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.model.anatomy import Design
from fingerexo_cli.model.build import load_model
from fingerexo_cli.model.generate import exo_model_text
from tests.conftest import MODELS

EXO = ["TFD", "TFP", "TE"]
DURATION_S = 4.0


@pytest.fixture(scope="module")
def model():
    return rig_model()


SCREENED = [c for c in CASES if LIBRARY[c.name].screened]    # second forms: test_forms.py and the benchmark's block (a)


@pytest.mark.parametrize("case", SCREENED, ids=[c.name for c in SCREENED])
def test_names_every_effect_fits_its_curve_and_closes_the_gap(model, case):
    hidden = case.instance("large")
    r = run_matrix_case(model, EXO, [hidden], noise_deg=0.2, duration_s=DURATION_S)
    assert r["named_exactly"], f"hid {hidden}, named {r['named']}"
    error = r["curve_error"][f"{case.name}@{case.location}"]
    assert error <= CURVE_TOLERANCE, f"curve error {error:.3f}"
    assert r["gap_shrink"] >= GAP_SHRINK, f"gap {r['gap_truth_before_rad']:.4f} -> {r['gap_truth_after_rad']:.4f} rad"


@pytest.mark.parametrize("name", ["joint_damping", "cable_slack", "joint_offset"])
def test_small_effects_under_one_degree_of_noise(model, name):
    case = CASE_BY_NAME[name]
    r = run_matrix_case(model, EXO, [case.instance("small")], noise_deg=1.0, duration_s=DURATION_S)
    assert r["named_right"], r["named"]
    assert r["gap_shrink"] >= GAP_SHRINK


def test_no_hidden_effect_reports_none_in_at_least_9_of_10_seeds(model):
    named = []
    for seed in range(10):
        r = run_matrix_case(model, EXO, [], noise_deg=1.0, duration_s=2.0,
                     seeds=(200 + 3 * seed, 201 + 3 * seed), heldout_seed=202 + 3 * seed)
        named.append(r["named"])
    assert sum(not n for n in named) >= 9, named


def test_two_hidden_effects_are_both_named(model):
    hidden = [EffectInstance("joint_damping", "mcp", {"c_Nms": 3e-3, "exponent": 1.0}),
              EffectInstance("cable_slack", "TE", {"slack_N": 0.5})]
    r = run_matrix_case(model, EXO, hidden, noise_deg=0.2, duration_s=DURATION_S)
    assert r["named_right"] and len(r["named"]) == 2, r["named"]
    assert r["gap_shrink"] >= GAP_SHRINK


def test_effects_the_data_cannot_tell_apart_are_reported_as_such(model):
    """A rig with an MCP encoder only, trials that never reach MCP's limits: a shifted MCP spring rest
    angle and an MCP encoder offset both move the one reading by a near-constant amount. The runner-up
    must be reported within the noise, not silently dropped."""
    hidden = [EffectInstance("sensor_offset", "mcp", {"offset_rad": 0.05})]
    fit = [synthesize(model, EXO, DURATION_S, noise_deg=1.0, seed=s, outputs=["mcp"], effects=hidden) for s in (31, 32)]
    held = [synthesize(model, EXO, DURATION_S, noise_deg=1.0, seed=33, outputs=["mcp"], effects=hidden)]
    d = diagnose(model, EXO, fit, held, effects=["sensor_offset", "joint_offset"], max_effects=1)
    assert {(e.name, e.location) for e in d.effects} <= {("sensor_offset", "mcp"), ("joint_offset", "mcp")}
    assert d.effects, "the offset itself is far above the noise"
    assert d.runner_up is not None and not d.distinguishable, d.runner_up


def test_names_a_hidden_damping_on_the_calibrated_default_model():
    """The workflow on the default (calibrated, strapped) model: the synthetic inputs about its own holding
    tensions, a 3e-3 N m s/rad MCP damping hidden, 0.2 deg noise: named, and the gap closes."""
    default = load_model(MODELS / "finger_exo.xml")
    case = CASE_BY_NAME["joint_damping"]
    r = run_matrix_case(default, EXO, [case.instance("large")], noise_deg=0.2, duration_s=DURATION_S)
    assert r["named_right"], r["named"]
    assert r["gap_shrink"] >= GAP_SHRINK


def test_diagnose_command_writes_report_model_and_plot(model, tmp_path):
    """The CLI end to end on files: report.json keys, an augmented model that loads and carries the
    effect, and the gap shrinks."""
    from typer.testing import CliRunner

    from fingerexo_cli.cli import app

    hidden = [EffectInstance("coulomb_friction", "dip", {"f_Nm": 1.5e-3})]
    paths = []
    for seed in (41, 42, 43):
        trial = synthesize(model, EXO, 5.0, noise_deg=0.2, seed=seed, effects=hidden)
        paths.append(write_measured(tmp_path / f"trial{seed}.csv", trial))
    out = tmp_path / "diag"
    rig = tmp_path / "rig.xml"
    rig.write_text(exo_model_text(Design(topology="rocking")))
    result = CliRunner().invoke(app, ["diagnose", "--model", str(rig), "--measured", str(paths[0]),
                                      "--measured", str(paths[1]), "--holdout", str(paths[2]), "--out", str(out)])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "report.json").read_text())
    assert set(report) >= {"effect", "gap_before", "gap_after", "candidates", "where", "runner_up"}
    assert [(e["name"], e["location"]) for e in report["effect"]] == [("coulomb_friction", "dip")]
    assert report["verdict"] == "explained", report["verdict_reason"]
    assert report["gap_after"] < 0.5 * report["gap_before"]
    assert all({"name", "location", "score", "heldout_rms"} <= set(c) for c in report["candidates"])
    assert report["where"]["concentrates"]["channel"] in ("dip", "exo_dist")
    assert (out / "report.png").stat().st_size > 10_000
    augmented = load_model(out / "model_augmented.xml")
    dof = augmented.jnt_dofadr[augmented.joint("dip").id]
    assert augmented.dof_frictionloss[dof] == pytest.approx(1.5e-3, rel=0.2)
    assert "run time" in result.output


def test_measured_file_errors_exit_2_with_one_line(tmp_path):
    from typer.testing import CliRunner

    from fingerexo_cli.cli import app

    bad = tmp_path / "bad.csv"
    bad.write_text("time,force_TE,q_mcp\n0,1,0\n0.01,-1,0\n")
    result = CliRunner().invoke(app, ["diagnose", "--measured", str(bad), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "bad.csv" in result.output and "force_TE" in result.output and "row 2" in result.output


def test_synth_command_hides_effects_and_writes_the_noise_free_truth(model, tmp_path):
    from typer.testing import CliRunner

    from fingerexo_cli.cli import app
    from fingerexo_cli.io.measured import read_measured

    runner = CliRunner()
    rig = tmp_path / "rig.xml"
    rig.write_text(exo_model_text(Design(topology="rocking")))
    args = ["synth", "--model", str(rig), "--effect", "sensor_offset", "--location", "mcp", "--param", "offset_rad=0.05",
            "--effect", "cable_slack", "--location", "TE", "--param", "cable_slack.slack_N=0.3",
            "--seed", "7", "--duration-s", "2"]
    assert runner.invoke(app, args + ["--out", str(tmp_path / "hidden.csv")]).exit_code == 0
    assert runner.invoke(app, ["synth", "--model", str(rig), "--seed", "7", "--duration-s", "2",
                               "--out", str(tmp_path / "plain.csv")]).exit_code == 0
    hidden = read_measured(tmp_path / "hidden.csv", model, EXO)
    plain = read_measured(tmp_path / "plain.csv", model, EXO)
    np.testing.assert_array_equal(hidden.tension_N["TE"], plain.tension_N["TE"])       # same inputs (seed)
    late = hidden.time_s > 1.5
    assert np.rad2deg(np.abs(hidden.angle_rad["dip"] - plain.angle_rad["dip"])[late].max()) > 0.5   # the slack shows
    bad = runner.invoke(app, ["synth", "--effect", "sensor_offset", "--location", "mcp", "--param", "offset_rad=2",
                              "--out", str(tmp_path / "x.csv")])
    assert bad.exit_code == 2 and "offset_rad" in bad.output
