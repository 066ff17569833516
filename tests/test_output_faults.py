"""Output faults across every command that writes, table-driven: ``--out`` an existing file, ``--out`` a
path under a file (the OS refuses: not a directory), and permission denied (for real where the tests do
not run as root; as root, which ignores permissions, by the OS error injected where the folder is
created and where a file is renamed into place). Each must be one line naming the path and the OS
error, exit code 2, and leave what was there untouched. Mid-run disk-full: ``tests/batch/test_study.py``."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from tests.conftest import CONFIGS, MODELS

runner = CliRunner()


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A short stored run (for plot and export) and a short measured trial (for diagnose)."""
    folder = tmp_path_factory.mktemp("stored")
    result = runner.invoke(app, ["run", str(CONFIGS / "healthy.yaml"), "--set", "trajectory.duration_s=0.1",
                                 "--out", str(folder / "run")])
    assert result.exit_code == 0, result.output
    measured = folder / "measured.csv"
    result = runner.invoke(app, ["synth", "--out", str(measured), "--duration-s", "1"])
    assert result.exit_code == 0, result.output
    return folder


# command -> argv given (stored folder, output path); the output is a folder unless named in FILE_OUTPUTS
COMMANDS = {
    "run": lambda s, o: ["run", str(CONFIGS / "healthy.yaml"), "--set", "trajectory.duration_s=0.05", "--out", o],
    "sweep": lambda s, o: ["sweep", str(CONFIGS / "smoke.yaml"), "--out", o, "--executor", "serial"],
    "experiment": lambda s, o: ["experiment", "weak_fdsi", "--out", o],
    "diagnose": lambda s, o: ["diagnose", "--measured", str(s / "measured.csv"), "--out", o],
    "fit-moment-arms": lambda s, o: ["fit-moment-arms", str(CONFIGS / "moment_arms.yaml"), "--out", o],
    "moment-arms": lambda s, o: ["moment-arms", str(MODELS / "finger_exo.xml"), "--out", o],
    "optimize": lambda s, o: ["optimize", str(CONFIGS / "optimize_stiffness.yaml"), "--out", o, "--executor", "serial"],
    "sensitivity": lambda s, o: ["sensitivity", str(CONFIGS / "sensitivity.yaml"), "--out", o, "--executor", "serial"],
    "reproduce": lambda s, o: ["reproduce", "--out", o, "--workers", "1"],
    "build-models": lambda s, o: ["build-models", "--priors", "--out", o],
    "plot": lambda s, o: ["plot", str(s / "run"), "--out", o],
    "export": lambda s, o: ["export", str(s / "run" / "series.h5"), "--out", o],
    "synth": lambda s, o: ["synth", "--out", o, "--duration-s", "0.5"],
}
FILE_OUTPUTS = {"synth": "trial.csv"}


def _one_line(result) -> str:
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert result.exit_code == 2, result.output
    assert len(lines) == 1, result.output
    return lines[0]


@pytest.mark.parametrize("command", [c for c in COMMANDS if c not in FILE_OUTPUTS])
def test_out_that_is_a_file_is_one_line_and_the_file_is_kept(command, stored, tmp_path):
    out = tmp_path / "a_file"
    out.write_text("keep me")
    line = _one_line(runner.invoke(app, COMMANDS[command](stored, str(out))))
    assert str(out) in line and "not a folder" in line, line
    assert out.read_text() == "keep me"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_out_under_a_file_is_one_line_naming_the_os_error(command, stored, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("keep me")
    out = blocker / "sub" / FILE_OUTPUTS.get(command, "")
    line = _one_line(runner.invoke(app, COMMANDS[command](stored, str(out).rstrip("/"))))
    assert str(blocker) in line and ("Not a directory" in line or "not a folder" in line), line
    assert blocker.read_text() == "keep me"


@pytest.mark.parametrize("command", ["run", "sweep", "experiment", "diagnose", "fit-moment-arms", "optimize",
                                     "sensitivity", "plot", "export", "synth"])
def test_permission_denied_is_one_line_and_nothing_is_left(command, stored, tmp_path, monkeypatch):
    parent = tmp_path / "locked"
    parent.mkdir()
    out = parent / "out" / FILE_OUTPUTS.get(command, "")
    if os.geteuid() != 0:
        parent.chmod(0o500)
    else:                              # root ignores permissions: the OS error is injected where it would arise
        real_mkdir, real_replace = Path.mkdir, os.replace

        def mkdir(self, *args, **kwargs):
            if str(self).startswith(str(parent)) and self != parent:
                raise PermissionError(errno.EACCES, "Permission denied", str(self))
            return real_mkdir(self, *args, **kwargs)

        def replace(src, dst, *args, **kwargs):
            if str(dst).startswith(str(parent)):
                raise PermissionError(errno.EACCES, "Permission denied", str(dst))
            return real_replace(src, dst, *args, **kwargs)

        monkeypatch.setattr(Path, "mkdir", mkdir)
        monkeypatch.setattr(os, "replace", replace)
    try:
        line = _one_line(runner.invoke(app, COMMANDS[command](stored, str(out).rstrip("/"))))
    finally:
        parent.chmod(0o700)
    assert str(parent) in line and "Permission denied" in line, line
    assert not [p for p in parent.rglob("*") if p.is_file()], "nothing may be left half-written"


def test_a_second_diagnose_that_fills_the_disk_leaves_the_earlier_result_byte_for_byte(stored, tmp_path, monkeypatch):
    out = tmp_path / "diagnosis"
    result = runner.invoke(app, ["diagnose", "--measured", str(stored / "measured.csv"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and not p.name.startswith(".fingerexo")}
    assert {"model_augmented.xml", "model_augmented.yaml", "report.json"} <= set(before)
    other = tmp_path / "other.csv"                 # another trial: the second run writes other bytes
    result = runner.invoke(app, ["synth", "--out", str(other), "--duration-s", "1", "--effect", "coulomb_friction",
                                 "--location", "mcp", "--param", "f_Nm=0.02"])
    assert result.exit_code == 0, result.output

    import fingerexo_cli.workflows.diagnose.run as diagnose_run

    written = {}
    real_write_augmented = diagnose_run.write_augmented

    def write_augmented(*args):
        paths = real_write_augmented(*args)
        written.update({p.name: p.read_bytes() for p in paths})
        return paths

    def full_disk(path, text):                 # the report is written after the augmented model
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(diagnose_run, "write_augmented", write_augmented)
    monkeypatch.setattr(diagnose_run, "write_text", full_disk)
    line = _one_line(runner.invoke(app, ["diagnose", "--measured", str(other), "--out", str(out)]))
    assert "No space left on device" in line and str(out / "report.json") in line, line
    assert written["model_augmented.yaml"] != before["model_augmented.yaml"], "the second run wrote the same model"
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and not p.name.startswith(".fingerexo")}
    assert after == before
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name or ".previous-" in p.name]
