"""Measured-trial files, replay and synthetic trials (the foundations of the discrepancy workflow)."""

import numpy as np
import pytest

from fingerexo_cli.io.measured import read_measured, write_measured
from fingerexo_cli.workflows.diagnose.replay import replay_measured
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.errors import DataError
from fingerexo_cli.model.build import build_model, load_model
from fingerexo_cli.config.trial import TrialSpec
from tests.conftest import MODELS

EXO = ["TFD", "TFP", "TE"]


@pytest.fixture(scope="module")
def model():
    return load_model(MODELS / "finger_exo.xml")


def test_synthetic_trial_round_trips_and_replays_to_zero_gap(model, tmp_path):
    trial = synthesize(model, EXO, duration_s=3.0, seed=1, outputs=["mcp", "pip", "dip"])
    path = write_measured(tmp_path / "trial.csv", trial)
    back = read_measured(path, model, EXO)
    assert set(back.angle_rad) == {"mcp", "pip", "dip"}
    np.testing.assert_allclose(back.tension_N["TE"], trial.tension_N["TE"], rtol=1e-8)
    gap = replay_measured(model, back, EXO, ["mcp", "pip", "dip"]).rms(back)
    assert max(gap.values()) < 1e-6                       # same model, same inputs: no discrepancy
    assert np.ptp(back.angle_rad["mcp"]) > np.deg2rad(30)  # the inputs move the finger


def test_sensor_noise_shows_as_its_own_rms(model):
    trial = synthesize(model, EXO, duration_s=3.0, noise_deg=1.0, seed=2, outputs=["mcp", "pip"])
    gap = replay_measured(model, trial, EXO, ["mcp", "pip"]).rms(trial)
    assert all(0.85 < np.rad2deg(v) < 1.15 for v in gap.values())


def test_a_stiffer_joint_in_the_model_leaves_a_gap_where_the_physics_differs(model):
    """Replay the nominal model's data on a model with 3x DIP stiffness: the DIP channel shows it most."""
    trial = synthesize(model, EXO, duration_s=3.0, seed=3, outputs=["mcp", "pip", "dip"])
    stiff = build_model(TrialSpec(joints={"dip": {"stiffness_scale": 3.0}}), tracked=[]).model
    gap = replay_measured(stiff, trial, EXO, ["mcp", "pip", "dip"]).rms(trial)
    assert gap["dip"] > 3 * max(gap["mcp"], gap["pip"]) and gap["dip"] > np.deg2rad(1.0)


@pytest.mark.parametrize("edit, message", [
    (lambda f: f.rename(columns={"force_TE": "force_TX"}), "unknown column 'force_TX'"),
    (lambda f: f.assign(time=f["time"].where(f.index != 5, f["time"][3])), "column 'time', row 6"),
    (lambda f: f.assign(q_mcp=f["q_mcp"].where(f.index != 7, np.nan)), "column 'q_mcp', row 8"),
    (lambda f: f.assign(force_TFD=f["force_TFD"].where(f.index != 2, -1.0)), "column 'force_TFD', row 3"),
    (lambda f: f.assign(q_pip=f["q_pip"].where(f.index != 4, 3.0)), "column 'q_pip', row 5"),
    (lambda f: f.drop(columns=["time"]), "column 'time' is missing"),
])
def test_malformed_files_are_one_line_errors_naming_file_column_and_row(model, tmp_path, edit, message):
    trial = synthesize(model, EXO, duration_s=0.5, seed=4, outputs=["mcp", "pip"])
    frame = edit(trial.to_frame())
    path = tmp_path / "bad.csv"
    frame.to_csv(path, index=False)
    with pytest.raises(DataError) as info:
        read_measured(path, model, EXO)
    text = str(info.value)
    assert str(path) in text and message in text and "\n" not in text


def test_synth_command_writes_a_file_that_reads_back(tmp_path, model):
    from typer.testing import CliRunner

    from fingerexo_cli.cli import app

    out = tmp_path / "trial.parquet"
    result = CliRunner().invoke(app, ["synth", "--out", str(out), "--noise-deg", "0.2", "--seed", "5",
                                      "--duration-s", "1.0"])
    assert result.exit_code == 0, result.output
    trial = read_measured(out, model, EXO)
    assert len(trial.time_s) == 101 and set(trial.tension_N) == set(EXO)
    assert min(trial.tension_N["TE"]) >= 0


def test_the_synthetic_inputs_reference_is_the_rigs_holding_tension():
    """synth.HOLD_REF_N is what holding_tensions gives on the prior-design rig, so synthetic trials on the
    rig keep the inputs the identification matrix was sized with."""
    from fingerexo_cli.workflows.diagnose.matrix import rig_model
    from fingerexo_cli.workflows.diagnose.synth import HOLD_REF_N, holding_tensions

    held = holding_tensions(rig_model(), list(HOLD_REF_N))
    np.testing.assert_allclose(held, list(HOLD_REF_N.values()), atol=0.006)
