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
    ("misspelt-required-key", "sweep", "s.yaml", STUDY.replace("trial:", "trail:") + "sweep: {parameters: {k1: [250]}}\n",
     "unknown key 'trail'"),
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
    ("unknown-bounded-actuator", "run", "t.yaml", MODEL + "excitation_bounds: {XYZ: [0, 1]}\n",
     "'excitation_bounds': unknown actuator 'XYZ' (model has: EDCI, EIP, FDPI, FDSI, TE, TFD, TFP)"),
    ("yaml11-octal", "run", "t.yaml", MODEL + "k1: 0750\n", "'k1': must be a number, not the string '0750'"),
    ("yaml11-sexagesimal", "run", "t.yaml", MODEL + "k1: 5:00\n", "'k1': must be a number, not the string '5:00'"),
    ("yaml11-yes", "run", "t.yaml", MODEL + "cmc: {kp: yes}\n", "'cmc.kp': must be a number, not the string 'yes'"),
    ("boolean-for-a-number", "run", "t.yaml", MODEL + "k1: true\n", "'k1': must be a number, not the boolean true"),
    ("recovery-level-above-one", "sweep", "s.yaml", STUDY + "pathology: [{name: recovery, level: 1.5}]\n",
     "'pathology.0.level': recovery: 1.5 is outside [0, 1]"),
    ("unknown-reference-joint", "run", "t.yaml",
     MODEL + "trajectory: {joints: {mcp: {amplitude_deg: 30}, pip: {amplitude_deg: 30}, foo: {amplitude_deg: 10}}}\n",
     "'trajectory.joints': unknown joint 'foo' (model has: dip, mcp, pip)"),
    ("unknown-held-joint", "run", "t.yaml", MODEL + "trajectory: {held_deg: {dipp: 0}}\n",
     "'trajectory.held_deg': unknown joint 'dipp'"),
    ("study-unknown-reference-joint", "sweep", "s.yaml",
     STUDY + "sweep: {parameters: {trajectory.joints.foo.amplitude_deg: [5, 10]}}\n",
     "'trajectory.joints': unknown joint 'foo'"),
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


def test_a_joint_of_more_than_one_angle_cannot_be_held(tmp_path):
    """A ball or free joint is not one angle: holding it is refused before anything runs (a model built
    here: a pendulum on a ball joint with one hinge below it)."""
    model = tmp_path / "ball.xml"
    model.write_text("""<mujoco><worldbody><body name="a"><joint name="root" type="ball"/>
      <geom size="0.01" mass="0.01"/><body name="b" pos="0 0 -0.1"><joint name="knee" axis="0 1 0"/>
      <geom size="0.01" mass="0.01"/></body></body></worldbody>
      <actuator><motor name="m" joint="knee" gear="1"/></actuator></mujoco>""")
    trial = tmp_path / "t.yaml"
    trial.write_text(f"model: {model}\ntrajectory: {{duration_s: 0.1, joints: {{knee: {{amplitude_deg: 10}}}}, "
                     "coupled: {}, held_deg: {root: 0}}\n")
    result = runner.invoke(app, ["validate", str(trial)])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert "joint 'root' is a ball joint" in result.output and str(trial) in result.output
    trial.write_text(f"model: {model}\ntrajectory: {{duration_s: 0.1, joints: {{knee: {{amplitude_deg: 10}}}}, "
                     "coupled: {}, held_deg: {kneee: 0}}\n")
    result = runner.invoke(app, ["validate", str(trial)])         # validate refuses an unknown name too
    assert result.exit_code == 2 and "unknown joint 'kneee' (model has: knee, root)" in result.output
    trial.write_text(f"model: {model}\ntrajectory: {{duration_s: 0.1, joints: {{knee: {{amplitude_deg: 10}}}}, "
                     "coupled: {}, held_deg: {}}\ncmc: {reserve_joints: [root]}\n")
    result = runner.invoke(app, ["validate", str(trial)])         # nor is a reserve on it one torque
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert "'cmc.reserve_joints': joint 'root' is a ball joint" in result.output


@pytest.mark.parametrize("override, text", [("cmc.kp=on", "not the string 'on'"), ("k1=", "empty value"),
                                            ("k1=0750", "not the string '0750'")])
def test_a_yaml_1_1_or_empty_override_is_refused(tmp_path, override, text):
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(CONFIGS / "healthy.yaml"), "--set", override, "--out", str(out)])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert text in result.output and not out.exists()


@pytest.mark.parametrize("kind, text", [("folder", "a folder, not a spec file"), ("device", "not a regular file"),
                                        ("deep", "nested too deeply to be a spec"),
                                        ("loop", "a symbolic link loop"),
                                        ("dangling", "a symbolic link to gone.yaml, which does not exist")])
def test_what_is_not_a_spec_file_says_what_it_is(tmp_path, kind, text):
    """A folder named x.yaml, a device (/dev/null), YAML nested 5000 deep (RecursionError in the parser), a
    symbolic link to itself and one to nothing: each says what it is, not 'file not found'."""
    import os

    if kind == "folder":
        path = tmp_path / "x.yaml"
        path.mkdir()
    elif kind == "device":
        path = os.devnull
    elif kind in ("loop", "dangling"):
        path = tmp_path / "x.yaml"
        path.symlink_to("x.yaml" if kind == "loop" else "gone.yaml")
    else:
        path = tmp_path / "deep.yaml"
        path.write_text("k1: " + "[" * 5000 + "]" * 5000 + "\n")
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert str(path) in result.output and text in result.output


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


@pytest.mark.parametrize("variants, text, hypothesis", [
    ("variants: {}\n", "variants", "i"),
    ("variants: {healthy: {pathology: [{name: weak_muscle_strength}]}}\n", "'healthy' is the baseline's name", "i"),
    ("variants: {recovery_15: {pathology: [{name: recovery, level: 0.15}]}}\n",
     "'variants': hypothesis v compares recovery_15 and recovery_85; missing recovery_85", "v"),
], ids=["no-variants", "variant-named-healthy", "hypothesis-v-without-its-85-percent-variant"])
def test_an_experiment_without_a_real_variant_is_refused(tmp_path, variants, text, hypothesis):
    path = tmp_path / "e.yaml"
    path.write_text(EXPERIMENT.replace("hypothesis: i", f"hypothesis: {hypothesis}") + variants)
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


def test_synth_on_a_model_without_cables_is_one_line_not_a_native_crash(tmp_path):
    """scipy's nnls is undefined on an empty matrix (it aborted the process with a double free, exit 134):
    synth refuses a model without exotendons first, and holding_tensions has nothing to solve."""
    from fingerexo_cli.workflows.diagnose.synth import holding_tensions
    import mujoco

    bare = tmp_path / "bare.xml"
    bare.write_text('<mujoco><worldbody><body><joint name="mcp" type="hinge"/>'
                    '<geom size="0.01"/></body></worldbody></mujoco>')
    result = runner.invoke(app, ["synth", "--model", str(bare), "--out", str(tmp_path / "s.csv")])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert str(bare) in result.output and "no exotendon actuator" in result.output
    assert holding_tensions(mujoco.MjModel.from_xml_path(str(bare)), []).shape == (0,)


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


def test_a_reference_outside_a_joints_range_is_refused_with_the_range(tmp_path):
    """MCP asked for 100 deg on a -50..90 deg joint (validate, run), and a sweep one of whose cases asks for
    it: refused before anything runs, naming the joint, the angle and the range."""
    trial = tmp_path / "past.yaml"
    trial.write_text("trajectory: {duration_s: 4.0, joints: {mcp: {amplitude_deg: 50}, pip: {amplitude_deg: 37.5}}}\n")
    for argv in (["validate", str(trial)], ["run", str(trial), "--out", str(tmp_path / "out")]):
        result = runner.invoke(app, argv)
        assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
        assert ("field 'trajectory.joints.mcp': the reference takes mcp to 100.0 deg, outside its range "
                "[-50, 90] deg") in result.output
    assert not (tmp_path / "out").exists()
    study = tmp_path / "study.yaml"
    study.write_text(f"trial: {CONFIGS / 'healthy.yaml'}\nsweep:\n  parameters:\n"
                     "    trajectory.joints.mcp.amplitude_deg: [30, 50]\n")
    result = runner.invoke(app, ["sweep", str(study), "--out", str(tmp_path / "sweep"), "--executor", "serial"])
    assert result.exit_code == 2 and "takes mcp to 100.0 deg" in result.output, result.output
    assert not (tmp_path / "sweep").exists()
