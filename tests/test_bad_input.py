"""Bad input across the commands, table-driven: each row writes a file (or passes an argument), runs one
command, and asserts exit code 2, a single line that names the file (or option) and the field, and that
the output folder was not created. Then the spec-reading rules with known answers: YAML 1.2 numbers,
one-key dotted overrides, duplicate keys."""

from __future__ import annotations

import pandas as pd
import pytest
from typer.testing import CliRunner

from fingerexo_cli.batch.plan import load_trial
from fingerexo_cli.cli import app
from fingerexo_cli.errors import SpecError
from tests.conftest import CONFIGS, MODELS

runner = CliRunner()
MODEL = f"model: {MODELS / 'finger_exo.xml'}\n"
STUDY = f"trial: {CONFIGS / 'healthy.yaml'}\noverrides: [trajectory.duration_s=0.05]\n"

# (id, command, file name, file content, text the one line must contain)
CASES = [
    ("string-number", "run", "t.yaml", MODEL + 'k1: "750"\n', "'k1': must be a number"),
    ("nan", "run", "t.yaml", MODEL + "k1: .nan\n", "'k1'"),
    ("inf-weight", "run", "t.yaml", MODEL + "cmc: {weights: {mcp: .inf}}\n", "cmc.weights"),
    ("negative-weight", "run", "t.yaml", MODEL + "cmc: {weights: {mcp: -1000}}\n", "must be >= 0"),
    ("nan-phase", "run", "t.yaml", MODEL + "trajectory: {joints: {mcp: {amplitude_deg: 30, phase_deg: .nan}}}\n",
     "phase_deg"),
    ("nan-held", "run", "t.yaml", MODEL + "trajectory: {held_deg: {mcp: .nan}}\n", "held_deg"),
    ("duplicate-key", "run", "t.yaml", MODEL + "k1: 250\nk1: 500\n", "duplicate key 'k1'"),
    ("empty-file", "run", "t.yaml", "", "empty"),
    ("binary-file", "run", "t.yaml", "\x00\x01\x02mujoco", "not a text file"),
    ("shorter-than-an-interval", "run", "t.yaml", MODEL + "trajectory: {duration_s: 0.001}\n",
     "shorter than one control interval"),
    ("unknown-exotendon", "run", "t.yaml", MODEL + "exotendons: [FOO]\n", "'exotendons': unknown actuator 'FOO'"),
    ("unknown-solver", "run", "t.yaml", MODEL + "cmc: {solver: nope}\n",
     "'cmc.solver': 'nope' is not an installed QP solver; installed: daqp, osqp"),
    ("untracked-aggregate", "run", "t.yaml", MODEL + "aggregate_joints: [exo_mid]\n",
     "'aggregate_joints': ['exo_mid'] are not tracked"),
    ("study-string-number", "sweep", "s.yaml", STUDY + 'sweep: {parameters: {k1: ["750"]}}\n', "k1"),
    ("study-duplicate-key", "sweep", "s.yaml", STUDY + "series: none\nseries: full\n", "duplicate key 'series'"),
    ("study-negative-weight", "sweep", "s.yaml", STUDY + "sweep: {parameters: {cmc.weights.mcp: [-1]}}\n",
     "must be >= 0"),
]


@pytest.mark.parametrize("command, name, content, text", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_naming_file_and_field_exit_2(tmp_path, command, name, content, text):
    path = tmp_path / name
    path.write_bytes(content.encode("latin-1"))
    out = tmp_path / "out"
    result = runner.invoke(app, [command, str(path), "--out", str(out)])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert str(path) in lines[0] and text in lines[0], lines[0]
    assert not out.exists(), "a refused input must not create the output folder"


def test_validate_refuses_what_run_refuses(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text(MODEL + "cmc: {weights: {mcp: -1000}}\n")
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 2 and "must be >= 0" in result.output


def test_scientific_notation_is_a_number_and_the_sweep_table_is_written(tmp_path):
    """PyYAML alone reads 7.5e2 as a string; the spec reader follows YAML 1.2 (750.0 N/m)."""
    study = tmp_path / "s.yaml"
    study.write_text(STUDY + "sweep: {parameters: {k1: [7.5e2, 1.0e3]}}\nseries: none\n")
    out = tmp_path / "out"
    result = runner.invoke(app, ["sweep", str(study), "--out", str(out), "--workers", "1", "--executor", "serial"])
    assert result.exit_code == 0, result.output
    table = pd.read_parquet(out / "metrics.parquet")
    assert list(table["k1"]) == [750.0, 1000.0] and set(table["status"]) == {"ok"}


def test_a_dotted_override_edits_one_key_of_a_default_mapping():
    trial = load_trial(CONFIGS / "healthy.yaml", ["cmc.weights.mcp=500"])
    assert trial.cmc.weights["mcp"] == 500.0
    assert trial.cmc.weights["pip"] == trial.cmc.weights["dip"] == 1000.0       # the other defaults kept
    motion = load_trial(CONFIGS / "healthy.yaml",
                        ["trajectory.joints.mcp.amplitude_deg=20"]).trajectory.joints
    assert motion["mcp"].amplitude_deg == 20.0 and motion["pip"].amplitude_deg == 37.5   # healthy.yaml's pip kept


def test_the_default_weight_override_runs_as_the_default(tmp_path):
    """Setting a weight to its default value changes nothing (it used to drop the other weights)."""
    a = load_trial(CONFIGS / "healthy.yaml", ["cmc.weights.mcp=1000"])
    b = load_trial(CONFIGS / "healthy.yaml")
    assert a.cmc.weights == b.cmc.weights


@pytest.mark.parametrize("text, value", [("7.5e2", 750.0), ("1.0e6", 1e6), ("1e-3", 1e-3), ("-2E+1", -20.0),
                                         ("750", 750), ("abc", "abc"), ('"7.5e2"', "7.5e2")])
def test_numbers_are_read_as_yaml_1_2_reads_them(text, value):
    from fingerexo_cli.config.base import parse_yaml_value

    assert parse_yaml_value(text) == value and type(parse_yaml_value(text)) is type(value)


def test_a_string_number_in_a_sweep_is_refused_before_anything_runs(tmp_path):
    from fingerexo_cli.batch.plan import load_study

    study = tmp_path / "s.yaml"
    study.write_text(STUDY + 'sweep: {parameters: {k1: ["750"]}}\n')
    with pytest.raises(SpecError, match="must be a number"):
        load_study(study)


EXPERIMENT = f"description: x\nhypothesis: i\ntrial: {CONFIGS / 'healthy.yaml'}\n"


@pytest.mark.parametrize("variants, text", [
    ("variants: {}\n", "variants"),
    ("variants: {healthy: {pathology: [{name: weak_muscle_strength}]}}\n", "'healthy' is the baseline's name"),
], ids=["no-variants", "variant-named-healthy"])
def test_an_experiment_without_a_real_variant_is_refused(tmp_path, variants, text):
    path = tmp_path / "e.yaml"
    path.write_text(EXPERIMENT + variants)
    result = runner.invoke(app, ["experiment", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and str(path) in lines[0] and text in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["validate", "experiment"])
def test_an_experiment_variant_naming_an_unknown_actuator_is_refused_before_anything_runs(tmp_path, command):
    path = tmp_path / "e.yaml"
    path.write_text(EXPERIMENT + "variants: {bad: {set: {excitation_bounds.XYZ: [0, 1]}}}\n")
    args = [command, str(path)] + (["--out", str(tmp_path / "out")] if command == "experiment" else [])
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and "variants.bad" in lines[0] and "XYZ" in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("config, summary", [("healthy.yaml", "ok: 1 case"), ("smoke.yaml", "ok: 12 cases"),
                                             ("optimize_stiffness.yaml", "ok: optimisation"),
                                             ("sensitivity.yaml", "ok: sensitivity"),
                                             ("moment_arms.yaml", "ok: moment-arm fit"),
                                             ("experiments/weak_fdsi.yaml", "ok: experiment")])
def test_validate_knows_every_kind_of_file(config, summary):
    result = runner.invoke(app, ["validate", str(CONFIGS / config)])
    assert result.exit_code == 0 and result.output.startswith(summary), result.output


def test_a_model_without_actuators_is_one_line(tmp_path):
    (tmp_path / "bare.xml").write_text('<mujoco><worldbody><body><joint name="mcp" type="hinge"/>'
                                       '<geom size="0.01"/></body></worldbody></mujoco>')
    path = tmp_path / "t.yaml"
    path.write_text("model: bare.xml\ntrajectory: {joints: {mcp: {amplitude_deg: 10}}, coupled: {}}\n"
                    "cmc: {weights: {mcp: 1000}}\n")
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "has no actuator for the CMC to drive" in result.output, result.output


def test_a_pathology_parameter_that_is_not_a_number_is_one_line(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(STUDY + "pathology: [{name: weak_muscle_strength, factor: abc}]\n")
    result = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "its parameters must be numbers" in result.output, result.output


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    folder = tmp_path_factory.mktemp("measured")
    assert runner.invoke(app, ["synth", "--out", str(folder / "t.csv"), "--duration-s", "2"]).exit_code == 0
    return folder, pd.read_csv(folder / "t.csv")


@pytest.mark.parametrize("edit, text", [
    (lambda d: d.head(3), "needs at least 1 s"),
    (lambda d: d.drop(columns=["force_TFD"]), "column 'force_TFD' is missing"),
    (lambda d: d.assign(force_TE=1e300), "above 10000 N"),
], ids=["three-rows", "missing-exotendon", "absurd-tension"])
def test_bad_measured_files_are_one_line(measured, tmp_path, edit, text):
    folder, frame = measured
    path = tmp_path / "bad.csv"
    edit(frame).to_csv(path, index=False)
    result = runner.invoke(app, ["diagnose", "--measured", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and str(path) in lines[0] and text in lines[0], lines
    assert not (tmp_path / "out").exists()
