"""Batch studies: identical results on every executor, failed and hung cases are rows, a killed worker
or an interrupted or crashed sweep resumes to the same table with every case exactly once."""

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool

import h5py
import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.batch.executors import MAX_ATTEMPTS, WORKER_DIED, run_tasks
from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.batch.study import is_complete, run_study
from fingerexo_cli.batch.worker import TEST_SLEEP_ENV, CaseOutcome, CaseTask
from tests.conftest import CONFIGS, MODELS

REPO = CONFIGS.parent
TIMING = ["wall_s", "build_s", "case_wall_s"]
# The FDSI excitation cap leaves 23 % of the torque to the reserves: these tests are about the study
# machinery, so they accept such cases as 'ok' (cmc.max_reserve_ratio: the user's opt-in).
EIGHT = {"trial": {"model": str(MODELS / "finger_exo.xml"), "trajectory": {"duration_s": 0.4},
                   "cmc": {"max_reserve_ratio": 1.0}},
         "sweep": {"parameters": {"k1": [250, 750], "k3": [400, 500, 600, 700]}},
         "pathology": [{"name": "weak_muscle_excitation", "muscle": "FDSI", "max": 0.05}]}


def write_study(folder, body, name="study.yaml"):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def table(out):
    return pd.read_parquet(out / "metrics.parquet")


def same_metrics(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a.drop(columns=TIMING), b.drop(columns=TIMING), check_exact=True)


@pytest.fixture(scope="module")
def eight(tmp_path_factory):
    """The 8-case study, run serially: the reference table."""
    folder = tmp_path_factory.mktemp("eight")
    study = write_study(folder, EIGHT)
    summary = run_study(study, folder / "serial", executor="serial", progress=False)
    return study, summary, table(folder / "serial")


def test_serial_run_writes_rows_series_and_manifest(eight):
    study, summary, rows = eight
    out = summary.out_dir
    assert summary.n_cases == 8 and summary.counts["ok"] == 8 and not summary.interrupted
    assert list(rows.columns[:4]) == ["case_id", "k1", "k3", "status"]
    for column in ("reason", "rms_deg_mcp", "bound_active_frac_FDSI", "wall_s", "case_wall_s", "bounded"):
        assert column in rows.columns, column
    assert rows["case_id"].is_unique and set(rows["bounded"]) == {"FDSI"}
    assert [(r.k1, r.k3) for r in rows.itertuples()] == [(k1, k3) for k1 in (250, 750) for k3 in (400, 500, 600, 700)]
    with h5py.File(out / "series.h5") as f:
        assert sorted(f) == sorted(rows["case_id"])
        group = f[rows["case_id"][0]]
        assert group["time_s"].shape == (4,) and group["q_rad"].shape == (4, 3)     # 40 samples, every 10th; MCP, PIP, DIP
        assert json.loads(group["force_N"].attrs["columns"])[0] == "FDSI"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["n_cases"] == 8 and manifest["complete"] and manifest["spec"]["series"] == "decimated"
    assert "git_revision" in manifest and "mujoco" in manifest["versions"]
    assert not (out / ".series").exists()


def test_process_pool_and_dask_give_the_serial_metrics(eight, tmp_path):
    study, _, reference = eight
    run_study(study, tmp_path / "process", workers=2, executor="process", progress=False)
    same_metrics(table(tmp_path / "process"), reference)
    pytest.importorskip("distributed")
    run_study(study, tmp_path / "dask", workers=2, executor="dask", progress=False)
    same_metrics(table(tmp_path / "dask"), reference)
    with h5py.File(tmp_path / "dask" / "series.h5") as f:
        assert len(f) == 8


def test_a_failing_case_is_a_row_and_the_sweep_completes(tmp_path):
    body = dict(EIGHT, sweep={"parameters": {"cmc.error_limit_deg": [10, 0.001]}}, series="none")
    summary = run_study(write_study(tmp_path, body), tmp_path / "out", executor="serial", progress=False)
    rows = table(tmp_path / "out")
    assert list(rows["status"]) == ["ok", "infeasible"] and "tracking error" in rows["reason"][1]
    assert summary.counts == {"ok": 1, "infeasible": 1, "error": 0} and not (tmp_path / "out" / "series.h5").exists()


@pytest.mark.parametrize("executor", ["serial", "process", "dask"])
def test_the_time_limit_turns_a_long_case_into_an_error_row(tmp_path, executor):
    if executor == "dask":
        pytest.importorskip("distributed")
    body = dict(EIGHT, sweep={"parameters": {"trajectory.duration_s": [0.3, 600]}}, time_limit_s=3, series="none")
    start = time.perf_counter()
    run_study(write_study(tmp_path, body), tmp_path / "out", workers=2, executor=executor, progress=False)
    assert time.perf_counter() - start < 20          # the 600 s case would take ~70 s
    rows = table(tmp_path / "out")
    assert list(rows["status"]) == ["ok", "error"] and "time limit of 3 s exceeded" in rows["reason"][1]


def test_a_hung_case_is_stopped_by_the_time_limit(tmp_path, monkeypatch):
    monkeypatch.setenv(TEST_SLEEP_ENV, "30")
    body = dict(EIGHT, sweep={"parameters": {"k1": [250]}}, time_limit_s=0.5)
    start = time.perf_counter()
    summary = run_study(write_study(tmp_path, body), tmp_path / "out", executor="serial", progress=False)
    assert time.perf_counter() - start < 5 and summary.counts["error"] == 1
    assert "time limit of 0.5 s exceeded" in table(tmp_path / "out")["reason"][0]


class FlakyRunner:
    """A runner whose pool 'breaks' for the first attempt of case 'b' and every attempt of 'dead'."""

    capacity = 2

    def __init__(self):
        self.calls = []

    def submit(self, task):
        self.calls.append(task.case_id)
        future = Future()
        if task.case_id == "dead" or (task.case_id == "b" and self.calls.count("b") == 1):
            future.set_exception(BrokenProcessPool("a worker died"))
        else:
            future.set_result(CaseOutcome(task.case_id, {"status": "ok", "reason": ""}))
        return future

    def is_broken(self, exc):
        return isinstance(exc, BrokenProcessPool)

    def failure_reason(self, exc):
        return repr(exc)

    def restart(self):
        pass

    def abandon(self, futures):
        return False

    def kill(self):
        pass


def test_a_dying_worker_is_retried_then_recorded_and_resume_runs_it_again():
    spec = TrialSpec()
    tasks = [CaseTask(case_id, spec, "test") for case_id in ("a", "b", "dead", "c")]
    outcomes = {}
    assert run_tasks(FlakyRunner(), tasks, lambda o: outcomes.__setitem__(o.case_id, o), lambda: False)
    assert {k: o.metrics["status"] for k, o in outcomes.items()} == {"a": "ok", "b": "ok", "dead": "error", "c": "ok"}
    reason = outcomes["dead"].metrics["reason"]
    assert reason.startswith(WORKER_DIED) and f"{MAX_ATTEMPTS} attempts" in reason
    assert not is_complete({"status": "error", "reason": reason})
    assert is_complete({"status": "error", "reason": "time limit of 1 s exceeded"})
    assert is_complete({"status": "infeasible", "reason": "tracking error"})


def _journal_lines(out) -> int:
    try:
        return len((out / ".journal.jsonl").read_text().splitlines())
    except FileNotFoundError:
        return 0


def _wait_for(predicate, timeout=60.0):
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise TimeoutError("condition not reached")
        time.sleep(0.02)


def _sweep_process(study, out, *extra, env=None):
    return subprocess.Popen([sys.executable, "-m", "fingerexo_cli.cli", "sweep", str(study), "--out", str(out), *extra],
                            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_killed_worker_and_ctrl_c_then_resume_give_every_case_once(eight, tmp_path):
    psutil = pytest.importorskip("psutil")
    study, _, reference = eight
    out = tmp_path / "out"
    sweep = _sweep_process(study, out, "--workers", "2", env={**os.environ, TEST_SLEEP_ENV: "0.6"})
    try:
        _wait_for(lambda: _journal_lines(out) >= 2)
        workers = [p for p in psutil.Process(sweep.pid).children(recursive=True)
                   if not p.children() and "resource_tracker" not in " ".join(p.cmdline())]
        assert workers, "no pool worker found"
        workers[0].kill()
        try:
            _wait_for(lambda: _journal_lines(out) >= 5)
        except TimeoutError:
            sweep.kill()
            raise AssertionError(f"killed {workers[0].cmdline()}; the sweep printed:\n{sweep.communicate()[0]}")
        sweep.send_signal(signal.SIGINT)
        output, _ = sweep.communicate(timeout=60)
    finally:
        sweep.kill()
    assert sweep.returncode == 130, output
    assert "interrupted" in output and "--resume" in output
    partial = table(out)
    assert 5 <= len(partial) < 8 and partial["case_id"].is_unique and set(partial["status"]) == {"ok"}

    result = CliRunner().invoke(app, ["sweep", str(study), "--out", str(out), "--resume", "--workers", "2"])
    assert result.exit_code == 0, result.output
    assert f"resume: {len(partial)} of 8 cases already done" in result.output
    assert f"{len(partial)} skipped" in result.output
    same_metrics(table(out), reference)
    with h5py.File(out / "series.h5") as f:
        assert sorted(f) == sorted(reference["case_id"])


def test_crashed_parent_then_resume_loses_nothing(eight, tmp_path):
    study, _, reference = eight
    out = tmp_path / "out"
    sweep = _sweep_process(study, out, "--executor", "serial", env={**os.environ, TEST_SLEEP_ENV: "0.3"})
    try:
        _wait_for(lambda: _journal_lines(out) >= 3)
        sweep.send_signal(signal.SIGKILL)
        sweep.communicate(timeout=30)
    finally:
        sweep.kill()
    done = _journal_lines(out)
    assert 3 <= done < 8 and not (out / "series.h5").exists()
    summary = run_study(study, out, executor="serial", resume=True, progress=False)
    assert summary.n_skipped == done and summary.n_run == 8 - done
    same_metrics(table(out), reference)
    with h5py.File(out / "series.h5") as f, h5py.File(reference_series(eight)) as g:
        assert sorted(f) == sorted(g)
        for case_id in g:
            for key in g[case_id]:
                assert (f[case_id][key][()] == g[case_id][key][()]).all(), (case_id, key)


def _same_series(path, reference) -> None:
    with h5py.File(path) as f, h5py.File(reference) as g:
        assert sorted(f) == sorted(g)
        for case_id in g:
            assert sorted(f[case_id]) == sorted(g[case_id]) and dict(f[case_id].attrs) == dict(g[case_id].attrs)
            for key in g[case_id]:
                assert (f[case_id][key][()] == g[case_id][key][()]).all(), (case_id, key)


def test_the_series_file_grows_during_the_sweep_and_a_failed_group_falls_back_to_the_spool(eight, tmp_path,
                                                                                         monkeypatch):
    """A fresh sweep writes each case's group as it comes and renames the file at the end (no partial
    file or spool left); where writing a group fails mid-sweep, the spooled cases are gathered instead:
    the same series.h5 either way."""
    from fingerexo_cli.batch import study as study_module

    study, summary, _ = eight
    assert not (summary.out_dir / ".series.partial.h5").exists() and not (summary.out_dir / ".series").exists()
    real, calls = study_module.write_group, {"n": 0}

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError("a group that cannot be written")
        return real(*args, **kwargs)

    monkeypatch.setattr(study_module, "write_group", failing)
    out = tmp_path / "out"
    run_study(study, out, executor="serial", progress=False)
    assert calls["n"] == 3                       # the growing file was given up at the failure
    assert not (out / ".series.partial.h5").exists() and not (out / ".series").exists()
    _same_series(out / "series.h5", reference_series(eight))


def reference_series(eight):
    return eight[1].out_dir / "series.h5"


def test_resume_of_a_finished_study_runs_nothing(eight, tmp_path):
    study, _, reference = eight
    out = tmp_path / "out"
    runner = CliRunner()
    first = runner.invoke(app, ["sweep", str(study), "--out", str(out), "--executor", "serial", "--series", "none"])
    assert first.exit_code == 0 and "8 cases (8 ok, 0 infeasible, 0 error)" in first.output, first.output
    again = runner.invoke(app, ["sweep", str(study), "--out", str(out), "--resume"])
    assert again.exit_code == 0 and "8 skipped" in again.output, again.output
    same_metrics(table(out), reference)
    assert len(table(out)) == 8 and not (out / "series.h5").exists()


def test_resume_rebuilds_a_corrupt_metrics_table_from_the_journal_or_refuses_without_one(eight, tmp_path):
    """metrics.parquet overwritten with garbage, the journal intact: --resume rebuilds the table from the
    journal and runs nothing again; with the journal emptied too, it refuses in one line (exit 2) and
    leaves the folder as it was."""
    study, _, reference = eight
    out = tmp_path / "out"
    runner = CliRunner()
    first = runner.invoke(app, ["sweep", str(study), "--out", str(out), "--executor", "serial", "--series", "none"])
    assert first.exit_code == 0, first.output
    (out / "metrics.parquet").write_bytes(b"not a parquet file")
    again = runner.invoke(app, ["sweep", str(study), "--out", str(out), "--resume"])
    assert again.exit_code == 0 and "rebuilt from the journal" in again.output and "8 skipped" in again.output, again.output
    same_metrics(table(out), reference)
    (out / "metrics.parquet").write_bytes(b"not a parquet file")
    (out / ".journal.jsonl").write_text("")
    refused = runner.invoke(app, ["sweep", str(study), "--out", str(out), "--resume"])
    lines = [line for line in refused.output.strip().splitlines() if line.strip()]
    assert refused.exit_code == 2 and len(lines) == 1 and "no case to rebuild it from" in lines[0], refused.output
    assert (out / "metrics.parquet").read_bytes() == b"not a parquet file"


def test_resume_runs_again_exactly_the_cases_whose_series_went_missing(eight, tmp_path):
    """A finished study with series; two groups deleted from series.h5: --resume runs those two cases
    and only those, and the folder ends with every case's row and series once."""
    study, _, reference = eight
    out = tmp_path / "out"
    run_study(study, out, executor="serial", series="decimated", progress=False)
    with h5py.File(out / "series.h5", "a") as f:
        groups = sorted(f.keys())
        lost = groups[:2]
        for name in lost:
            del f[name]
    summary = run_study(study, out, executor="serial", series="decimated", resume=True, progress=False)
    assert summary.n_run == 2 and summary.n_skipped == 6
    same_metrics(table(out).sort_values("case_id").reset_index(drop=True),
                 reference.sort_values("case_id").reset_index(drop=True))
    with h5py.File(out / "series.h5") as f:
        assert sorted(f.keys()) == groups


def test_a_second_writer_is_refused_and_the_first_studys_results_stay_whole(eight, tmp_path):
    """Two sweeps on one --out: the second is refused (exit 2, one line naming the holder) while the
    first runs; the first then finishes with every case of its own study."""
    study, _, reference = eight
    other = write_study(tmp_path / "other", {**EIGHT, "sweep": {"parameters": {"k1": [250]}}})
    out = tmp_path / "out"
    first = _sweep_process(study, out, "--executor", "serial", env={**os.environ, TEST_SLEEP_ENV: "0.3"})
    try:
        _wait_for(lambda: _journal_lines(out) >= 1)
        second = CliRunner().invoke(app, ["sweep", str(other), "--out", str(out), "--executor", "serial"])
        output, _ = first.communicate(timeout=120)
    finally:
        first.kill()
    assert second.exit_code == 2, second.output
    lines = [line for line in second.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and "in use by another fingerexo run" in lines[0] and f"pid {first.pid}" in lines[0], lines
    assert first.returncode == 0, output
    same_metrics(table(out), reference)
    with h5py.File(out / "series.h5") as f:
        assert sorted(f) == sorted(reference["case_id"])


def test_resume_of_a_changed_study_is_refused(eight, tmp_path):
    study, _, _ = eight
    out = tmp_path / "out"
    short = write_study(tmp_path / "a", {**EIGHT, "sweep": {"parameters": {"k1": [250]}}})
    run_study(short, out, executor="serial", progress=False)
    changed = write_study(tmp_path / "b", {**EIGHT, "trial": {**EIGHT["trial"], "trajectory": {"duration_s": 0.3}},
                                           "sweep": {"parameters": {"k1": [250]}}})
    series_in_file = write_study(tmp_path / "c", {**EIGHT, "sweep": {"parameters": {"k1": [250]}}, "series": "full"})
    for path, extra in ((changed, []), (short, ["--series", "full"]), (series_in_file, [])):
        result = CliRunner().invoke(app, ["sweep", str(path), "--out", str(out), "--resume", "--executor", "serial",
                                          *extra])
        assert result.exit_code == 2 and "holds the results of a different study" in result.output, result.output
    assert len(table(out)) == 1                                       # untouched
    again = CliRunner().invoke(app, ["sweep", str(short), "--out", str(out), "--resume", "--executor", "serial"])
    assert again.exit_code == 0 and "resume: 1 of 1 cases already done" in again.output, again.output


def test_no_process_of_a_sweep_outlives_its_killed_parent(eight, tmp_path):
    psutil = pytest.importorskip("psutil")
    study, _, _ = eight
    sweep = _sweep_process(study, tmp_path / "out", "--workers", "2", env={**os.environ, TEST_SLEEP_ENV: "2"})
    try:
        _wait_for(lambda: len(psutil.Process(sweep.pid).children(recursive=True)) >= 3)
        time.sleep(1.0)
        family = psutil.Process(sweep.pid).children(recursive=True)
        sweep.send_signal(signal.SIGKILL)
        sweep.wait(timeout=30)              # not communicate(): a leftover child would hold the pipe open
    finally:
        sweep.kill()
    time.sleep(5.0)
    alive = [p for p in family if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    assert not alive, [" ".join(p.cmdline()[:4]) for p in alive]


def test_an_output_path_that_is_a_file_is_one_line(eight, tmp_path):
    study, _, _ = eight
    out = tmp_path / "a_file"
    out.write_text("not a folder")
    result = CliRunner().invoke(app, ["sweep", str(study), "--out", str(out), "--executor", "serial"])
    assert result.exit_code == 2, result.output
    assert [line for line in result.output.splitlines() if line.strip()] == [
        f"error: {out}: exists and is not a folder (--out needs a folder)"]
    assert out.read_text() == "not a folder"


def test_a_full_disk_mid_sweep_is_one_line_keeps_the_finished_cases_and_resume_completes(eight, tmp_path,
                                                                                        monkeypatch):
    """The disk fills while the third case is journalled: one OutputError line naming the journal, the
    two finished cases stay in the journal, and --resume (disk free again) runs exactly the other six."""
    import errno

    from fingerexo_cli.errors import OutputError
    from fingerexo_cli.io import store

    study, _, reference = eight
    out = tmp_path / "out"
    real_append, calls = store.Journal.append, {"n": 0}

    def append(self, record):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        real_append(self, record)

    monkeypatch.setattr(store.Journal, "append", append)
    with pytest.raises(OutputError, match=r"\.journal\.jsonl: cannot write: No space left on device"):
        run_study(study, out, executor="serial", progress=False)
    assert _journal_lines(out) == 2
    monkeypatch.setattr(store.Journal, "append", real_append)
    summary = run_study(study, out, executor="serial", resume=True, progress=False)
    assert summary.n_skipped == 2 and summary.n_run == 6
    same_metrics(table(out), reference)


def test_the_series_file_describes_itself_and_the_manifest_names_the_model(eight):
    """Each case group carries its swept values; every dataset its units and column names, with time_s as
    the dimension scale of its first axis; the manifest holds the model file's SHA-256."""
    import hashlib
    import json

    _, summary, reference = eight
    with h5py.File(summary.out_dir / "series.h5") as f:
        for case in reference.itertuples():
            group = f[case.case_id]
            assert (group.attrs["k1"], group.attrs["k3"]) == (case.k1, case.k3)
            assert group["q_rad"].attrs["units"] == "rad" and group["force_N"].attrs["units"] == "N"
            assert group["excitation"].attrs["units"] == "1" and group["time_s"].attrs["units"] == "s"
            assert json.loads(group["force_N"].attrs["columns"])[:2] == ["FDSI", "FDPI"]
            assert group["q_rad"].dims[0][0].name.endswith("/time_s")
            assert [x.decode() for x in group["q_rad"].dims[1][0][()]] == ["mcp", "pip", "dip"]   # labels
            assert group["joint_reaction_N"].dims[2][0].name.endswith("/axis")
    manifest = json.loads((summary.out_dir / "manifest.json").read_text())
    assert manifest["model_sha256"] == hashlib.sha256((MODELS / "finger_exo.xml").read_bytes()).hexdigest()


def test_a_sweep_case_opens_in_xarray_in_one_line(eight):
    """The README's line: every axis labelled (time, joint and actuator names), the swept values as
    attributes; the values are the ones h5py reads."""
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    _, summary, reference = eight
    case = reference["case_id"].iloc[3]
    ds = xr.open_dataset(summary.out_dir / "series.h5", group=case, engine="h5netcdf")
    assert ds.attrs["k3"] == reference["k3"].iloc[3]
    assert list(ds["q_rad"].dims) == ["time_s", "joint"] and list(ds["joint"].values) == ["mcp", "pip", "dip"]
    assert ds["force_N"].attrs["units"] == "N" and "TFD" in ds["tendon_actuator"].values
    with h5py.File(summary.out_dir / "series.h5") as f:
        np.testing.assert_array_equal(ds["q_rad"].sel(joint="pip").values, f[case]["q_rad"][:, 1])
        np.testing.assert_array_equal(ds["time_s"].values, f[case]["time_s"][()])
