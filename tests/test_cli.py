"""CLI: fingerexo run writes its files; bad input gets one line naming file and field, exit 2."""

import json

import h5py
import pandas as pd
import pytest
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from tests.conftest import CONFIGS

runner = CliRunner()


def test_run_writes_parquet_h5_and_manifest(tmp_path):
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(CONFIGS / "healthy.yaml"), "--set", "trajectory.duration_s=0.5",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    table = pd.read_parquet(out / "metrics.parquet")
    assert len(table) == 1 and table["status"][0] == "ok"
    for column in ("finger_angle_error_deg", "mean_muscle_force_N", "mean_exotendon_force_N", "joint_reaction_N",
                   "rms_deg_mcp",
                   "mean_force_N_TFD", "mean_active_force_N_FDSI", "mean_excitation_TE", "reserve_ratio",
                   "peak_tension_N_TE", "excursion_mm_TFD", "peak_power_W_TFP", "work_J_TE",
                   "peak_spring_force_N_k4", "status", "reason", "sim_s", "wall_s", "build_s"):
        assert column in table.columns, column
    with h5py.File(out / "series.h5") as f:
        assert f["q_rad"].shape[0] == f["time_s"].shape[0] == 50
        assert json.loads(f["force_N"].attrs["columns"])[:4] == ["FDSI", "FDPI", "EDCI", "EIP"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["spec"]["trajectory"]["duration_s"] == 0.5 and all(name in manifest["versions"] for name in ("mujoco", "numpy", "scipy", "daqp", "osqp"))


@pytest.mark.parametrize("content, field", [
    ("model: ../models/finger_exo.xml\nk5: 100\n", "k5"),
    ("model: ../models/finger_exo.xml\nk1: -5\n", "k1"),
    ("model: ../models/finger_exo.xml\nk1: stiff\n", "k1"),
    ("model: ../models/finger_exo.xml\nexcitation_bounds: {FDSI: [0, 1.5]}\n", "excitation_bounds"),
    ("model: ../models/nope.xml\n", "model"),
    ("model: ../models/finger_exo.xml\nexcitation_bounds: {XYZ: [0, 1]}\n", "excitation_bounds"),
    ("model: ../models/finger_exo.xml\ncmc: {interval: 0.01}\n", "interval"),
])
def test_bad_input_is_one_line_with_file_and_field(tmp_path, content, field):
    config = tmp_path / "configs" / "bad.yaml"
    config.parent.mkdir()
    (tmp_path / "models").symlink_to(CONFIGS.parent / "models")
    config.write_text(content)
    result = runner.invoke(app, ["run", str(config), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert str(config) in lines[0].replace("\n", "") and field in lines[0]
    assert not (tmp_path / "out").exists()


def test_missing_config_file_exits_2(tmp_path):
    result = runner.invoke(app, ["run", str(tmp_path / "none.yaml")])
    assert result.exit_code == 2 and "file not found" in result.output


def test_every_command_has_help_and_is_in_readme():
    readme = (CONFIGS.parent / "README.md").read_text()
    for command in app.registered_commands:
        name = command.name or command.callback.__name__.replace("_", "-")
        assert runner.invoke(app, [name, "--help"]).exit_code == 0
        assert f"fingerexo {name}" in readme, name


def test_version_is_the_installed_packages():
    from importlib import metadata

    result = runner.invoke(app, ["--version"])
    lines = result.output.strip().splitlines()
    assert result.exit_code == 0 and lines[0] == f"fingerexo {metadata.version('fingerexo')}"
    for name in ("mujoco", "numpy", "scipy", "daqp", "osqp"):
        assert f"{name} {metadata.version(name)}" in lines[1], name


def test_the_python_api_names_the_libraries_behind_the_commands():
    import fingerexo_cli

    for name in fingerexo_cli.__all__:
        assert callable(getattr(fingerexo_cli, name)), name
    trial = fingerexo_cli.load_trial(CONFIGS / "healthy.yaml", ["trajectory.duration_s=0.1"])
    assert fingerexo_cli.run_trial(trial, want_series=False).metrics["status"] == "ok"
    with pytest.raises(AttributeError):
        fingerexo_cli.not_a_function
