"""fingerexo export: a stored run's or sweep case's series as OpenSim .sto (read back with the storage
reader) or as one CSV, every sample kept; a file with several trials needs --case."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.io.opensim import read_storage
from fingerexo_cli.io.store import read_series
from tests.conftest import CONFIGS

runner = CliRunner()


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "healthy"
    result = runner.invoke(app, ["run", str(CONFIGS / "healthy.yaml"), "--set", "trajectory.duration_s=0.3",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_a_runs_series_exports_to_sto_files_that_read_back(run_folder, tmp_path):
    result = runner.invoke(app, ["export", str(run_folder / "series.h5"), "--to", "sto", "--out", str(tmp_path / "x")])
    assert result.exit_code == 0, result.output
    arrays, attrs = next(iter(read_series(run_folder / "series.h5").values()))
    states = read_storage(tmp_path / "x" / "states.sto")
    # every sample kept, and the end state: a 0.3 s trial's states end at 0.3 s, not at the last interval
    np.testing.assert_allclose(states.time, np.append(arrays["time_s"], 0.3), atol=1e-12)
    k = attrs["q_rad"].index("mcp")
    np.testing.assert_allclose(np.deg2rad(states.columns["mcp"][:-1]), arrays["q_rad"][:, k], atol=1e-7)
    np.testing.assert_allclose(np.deg2rad(states.columns["mcp"][-1]), arrays["final_q_rad"][0, k], atol=1e-7)
    m = attrs["fiber_length_m"].index("FDSI")
    np.testing.assert_allclose(states.columns["FDSI.fiber_length"][:-1], arrays["fiber_length_m"][:, m], rtol=1e-6)
    assert 0.01 < states.columns["FDSI.fiber_length"].min() < states.columns["FDSI.fiber_length"].max() < 0.3
    forces = read_storage(tmp_path / "x" / "actuator_forces.sto")
    np.testing.assert_allclose(forces.time, arrays["time_s"])                 # one row per control interval
    j = attrs["force_N"].index("TFD")
    np.testing.assert_allclose(forces.columns["TFD"], arrays["force_N"][:, j], rtol=1e-6, atol=1e-6)


def test_the_fibre_length_follows_the_muscle_path(run_folder):
    """MuJoCo's rigid-tendon muscle: fibre length = actuator length - (lengthrange[0] - range[0] L0), so it
    changes exactly as the tendon path does; FDSI (a flexor) shortens as the finger flexes."""
    arrays, attrs = next(iter(read_series(run_folder / "series.h5").values()))
    fdsi = arrays["fiber_length_m"][:, attrs["fiber_length_m"].index("FDSI")]
    flexion = arrays["q_rad"][:, attrs["q_rad"].index("pip")]
    assert np.corrcoef(fdsi, flexion)[0, 1] < -0.9


def test_a_runs_series_exports_to_an_opensim_motion(run_folder, tmp_path):
    result = runner.invoke(app, ["export", str(run_folder / "series.h5"), "--to", "mot", "--out", str(tmp_path / "m")])
    assert result.exit_code == 0, result.output
    arrays, attrs = next(iter(read_series(run_folder / "series.h5").values()))
    motion = read_storage(tmp_path / "m" / "motion.mot")
    assert motion.in_degrees and motion.labels == ["mcp", "pip", "dip"]
    np.testing.assert_allclose(motion.time[-1], 0.3)
    np.testing.assert_allclose(np.deg2rad(motion.columns["pip"][:-1]), arrays["q_rad"][:, 1], atol=1e-7)


def test_a_runs_series_exports_to_one_csv_with_named_columns(run_folder, tmp_path):
    result = runner.invoke(app, ["export", str(run_folder / "series.h5"), "--to", "csv", "--out", str(tmp_path / "c")])
    assert result.exit_code == 0, result.output
    table = pd.read_csv(tmp_path / "c" / "trial.csv")
    arrays, attrs = next(iter(read_series(run_folder / "series.h5").values()))
    assert len(table) == len(arrays["time_s"]) + 1 and table["time_s"].iloc[-1] == pytest.approx(0.3)
    assert np.isnan(table["force_N.TE"].iloc[-1]) and not np.isnan(table["q_rad.pip"].iloc[-1])
    table = table.iloc[:-1]
    np.testing.assert_allclose(table["force_N.TE"], arrays["force_N"][:, attrs["force_N"].index("TE")], rtol=1e-9)
    assert {"time_s", "q_rad.pip", "excitation.FDSI", "joint_reaction_N.mcp"} <= set(table.columns)


def test_a_sweeps_file_needs_a_case_and_exports_the_one_named(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text(f"trial: {CONFIGS / 'healthy.yaml'}\noverrides: [trajectory.duration_s=0.1]\n"
                     "sweep: {parameters: {k1: [250, 750]}}\nseries: full\n")
    out = tmp_path / "sweep"
    assert runner.invoke(app, ["sweep", str(study), "--out", str(out), "--executor", "serial"]).exit_code == 0
    series = out / "series.h5"
    refused = runner.invoke(app, ["export", str(series), "--to", "csv", "--out", str(tmp_path / "e")])
    assert refused.exit_code == 2 and "holds 2 trials; name one" in refused.output, refused.output
    case = sorted(read_series(series))[1]
    done = runner.invoke(app, ["export", str(series), "--case", case, "--to", "sto", "--out", str(tmp_path / "e")])
    assert done.exit_code == 0, done.output
    assert read_storage(tmp_path / "e" / "states.sto").columns["pip"].size > 5
    missing = runner.invoke(app, ["export", str(series), "--case", "nope", "--out", str(tmp_path / "f")])
    assert missing.exit_code == 2 and "--case 'nope': not in" in missing.output


def test_an_experiment_variant_exports_to_sto(tmp_path):
    """An experiment's manifest names its baseline trial (and so the model): a variant exports like a run."""
    experiment = tmp_path / "e.yaml"
    experiment.write_text(f"description: x\nhypothesis: ii\ntrial: {CONFIGS / 'healthy.yaml'}\n"
                          "variants: {stiff: {pathology: [{name: hypertonicity, factor: 2.0}]}}\n")
    out = tmp_path / "exp"
    ran = runner.invoke(app, ["experiment", str(experiment), "--out", str(out)])
    assert ran.exit_code == 0, ran.output
    done = runner.invoke(app, ["export", str(out / "series.h5"), "--case", "stiff", "--to", "sto",
                               "--out", str(tmp_path / "x")])
    assert done.exit_code == 0, done.output
    assert read_storage(tmp_path / "x" / "states.sto").columns["mcp"].size > 5
