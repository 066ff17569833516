"""Ctrl-C in every long command, table-driven: each row starts the real command in a subprocess, sends
SIGINT while it works (as soon as it holds its output folder, or after a few seconds for the one-file
commands), and asserts exit code 130, one 'interrupted' line and no traceback, no half-written file
(no temporary names left, every file that is there is whole), the output folder unlocked and no child
process left. Sweeps, optimise and sensitivity (which stop cleanly and flush) are tested in their own
modules."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import filelock
import pandas as pd
import psutil
import pytest

from fingerexo_cli.io.store import HOLDER_FILE, LOCK_FILE
from tests.conftest import CONFIGS, MODELS

LONG_S = 300.0          # a trial long enough that the signal always lands while it runs


def _long_trial(tmp_path: Path) -> Path:
    path = tmp_path / "long.yaml"
    path.write_text(f"model: {MODELS / 'finger_exo.xml'}\ntrajectory: {{duration_s: {LONG_S}}}\n")
    return path


def _long_experiment(tmp_path: Path) -> Path:
    path = tmp_path / "long_experiment.yaml"
    path.write_text(f"description: long\nhypothesis: i\ntrial: {_long_trial(tmp_path)}\n"
                    "variants:\n  weak: {pathology: [{name: weak_muscle_strength, muscle: FDSI, factor: 0.5}]}\n")
    return path


def _measured(tmp_path: Path) -> Path:
    path = tmp_path / "measured.csv"
    subprocess.run([sys.executable, "-m", "fingerexo_cli.cli", "synth", "--out", str(path), "--duration-s", "6",
                    "--effect", "coulomb_friction", "--location", "pip", "--noise-deg", "0.2"],
                   check=True, capture_output=True, timeout=120)
    return path


# (id, argv after 'fingerexo' given tmp_path and the output path, output kind: folder or file)
COMMANDS = {
    "run": (lambda tmp, out: ["run", str(_long_trial(tmp)), "--out", str(out)], "folder"),
    "experiment": (lambda tmp, out: ["experiment", str(_long_experiment(tmp)), "--out", str(out)], "folder"),
    "diagnose": (lambda tmp, out: ["diagnose", "--measured", str(_measured(tmp)), "--out", str(out),
                                   "--workers", "2"], "folder"),
    "fit-moment-arms": (lambda tmp, out: ["fit-moment-arms", str(CONFIGS / "moment_arms.yaml"), "--out", str(out)],
                        "folder"),
    "reproduce": (lambda tmp, out: ["reproduce", "--out", str(out), "--workers", "1"], "folder"),
    "synth": (lambda tmp, out: ["synth", "--out", str(out), "--duration-s", "600"], "file"),
}


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_until_working(process: subprocess.Popen, out: Path, kind: str) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        if kind == "folder" and (out / HOLDER_FILE).is_file():
            time.sleep(0.3)
            return
        if kind == "file" and psutil.Process(process.pid).cpu_times().user > 4.0:   # imports done, simulating
            return
        time.sleep(0.02)
    raise AssertionError("the command never started its work")


def _whole(path: Path) -> None:
    """A file that is there is readable as what its suffix says."""
    if path.suffix == ".json":
        json.loads(path.read_text())
    elif path.suffix == ".parquet":
        pd.read_parquet(path)
    elif path.suffix == ".csv":
        pd.read_csv(path)
    elif path.suffix == ".h5":
        import h5py
        with h5py.File(path):
            pass


@pytest.mark.parametrize("command", list(COMMANDS))
def test_ctrl_c_stops_cleanly(command, tmp_path):
    argv_of, kind = COMMANDS[command]
    out = tmp_path / ("out" if kind == "folder" else "out.csv")
    argv = argv_of(tmp_path, out)
    # (preexec_fn: a Ctrl-C-able child even where pytest itself runs with SIGINT ignored, as a background
    # job of a non-interactive shell does, which every child would otherwise inherit)
    process = subprocess.Popen([sys.executable, "-m", "fingerexo_cli.cli", *argv], preexec_fn=_sigint_default,
                               stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        _wait_until_working(process, out, kind)
        family = [psutil.Process(process.pid), *psutil.Process(process.pid).children(recursive=True)]
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert lines and lines[-1].startswith("interrupted"), stderr
    time.sleep(3.0)
    alive = [p for p in family[1:] if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    assert not alive, [" ".join(p.cmdline()[:4]) for p in alive]
    files = [p for p in (out.rglob("*") if kind == "folder" else [out]) if p.is_file()]
    assert not [p for p in tmp_path.rglob("*.tmp*")], "a temporary file was left"
    for path in files:
        _whole(path)
    if kind == "folder":
        assert not (out / HOLDER_FILE).exists()
        filelock.FileLock(str(out / LOCK_FILE), timeout=0).acquire()      # free again


def _signal_a_sweep(tmp_path, signum, code, word, to_group: bool):
    """The signal ``delay_s`` after the sweep holds its output folder (its imports done, its handlers in
    place): at once (the forkserver and the workers starting) and while the cases run. Timed from the
    start of the process instead, a loaded machine (the suite on two cores) can land it in the interpreter's
    start-up, before any of the command's code runs, where Python itself ends the process."""
    for delay_s in (0.0, 0.8):
        out = tmp_path / f"out_{delay_s}"
        process = subprocess.Popen([sys.executable, "-m", "fingerexo_cli.cli", "sweep", str(CONFIGS / "smoke.yaml"),
                                    "--out", str(out), "--workers", "2"], preexec_fn=_sigint_default,
                                   start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 120
            while not (out / HOLDER_FILE).is_file() and process.poll() is None and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(delay_s)
            family = [psutil.Process(process.pid), *psutil.Process(process.pid).children(recursive=True)]
            if to_group:
                os.killpg(process.pid, signum)
            else:
                process.send_signal(signum)
            stdout, stderr = process.communicate(timeout=60)
        finally:
            process.kill()
        if process.returncode == 0 and "12 cases" in stdout:
            continue                              # it had finished before the signal landed
        assert process.returncode == code, (delay_s, stdout + stderr)
        assert "Traceback" not in stdout + stderr and "Aborted" not in stdout + stderr, (delay_s, stdout + stderr)
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert lines and lines[-1].startswith(word), (delay_s, stderr)
        time.sleep(1.0)
        alive = [p for p in family[1:] if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
        assert not alive, (delay_s, [" ".join(p.cmdline()[:4]) for p in alive])


SIGNALS = [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")]


@pytest.mark.parametrize("signum, code, word", SIGNALS, ids=["ctrl-c", "sigterm"])
def test_a_signal_to_the_whole_process_group_at_any_moment_of_a_sweep_stops_it_in_one_line(signum, code, word,
                                                                                         tmp_path):
    """A terminal's Ctrl-C reaches every process of the group: the command, multiprocessing's forkserver
    (which imports the trial code for its first seconds: now started ignoring the signal) and the workers.
    Wanted at every moment: 130 / 143, one line, no traceback, no child left."""
    _signal_a_sweep(tmp_path, signum, code, word, to_group=True)


def test_sigterm_stops_a_run_as_ctrl_c_does_with_exit_143(tmp_path):
    out = tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-m", "fingerexo_cli.cli", "run", str(_long_trial(tmp_path)),
                                "--out", str(out)], preexec_fn=_sigint_default, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        _wait_until_working(process, out, "folder")
        process.send_signal(signal.SIGTERM)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 143, stdout + stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr and lines and lines[-1].startswith("terminated: fingerexo run stopped"), stderr
    assert not (out / HOLDER_FILE).exists()
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name], "the staging folder was left"


def test_a_stop_clears_the_interpreters_unhandled_ctrl_c_flag(capfd):
    """A KeyboardInterrupt out of code run through ``PyRun_String`` (MuJoCo's bindings do, as they are
    imported) sets CPython's flag that ends the process by SIGINT at exit, whatever its exit code: the
    stop clears it. The flag is a CPython 3.11 symbol (in ``_PyRuntime`` from 3.12)."""
    import ctypes

    from fingerexo_cli.cli import _forget_unhandled_interrupt

    try:
        flag = ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt")
    except (AttributeError, ValueError):
        pytest.skip("this interpreter keeps the flag where ctypes cannot read it (CPython 3.12+)")
    try:
        ctypes.pythonapi.PyRun_SimpleString(b"raise KeyboardInterrupt")
        assert flag.value == 1, "a KeyboardInterrupt out of PyRun_String no longer sets the flag"
        _forget_unhandled_interrupt()
        assert flag.value == 0
    finally:
        flag.value = 0                 # this test process must not end by SIGINT
    capfd.readouterr()
