"""Batch studies: a validated study's cases fan out over an executor; this process is the single writer.

``run_study`` writes, in the output folder:

* ``metrics.parquet``: one row per case, in case order: ``case_id``, each swept parameter (column named
  by its dotted path), ``status``, ``reason``, every metric, ``wall_s`` (CMC loop, or the whole case
  when it failed before), ``case_wall_s`` (the whole case in its worker) and ``bounded`` (the actuators a
  pathology edit bounded, comma-joined). Rewritten atomically every few seconds and at the end.
* ``.journal.jsonl``: one line per finished case, flushed as it is written, so a crash loses nothing;
  ``--resume`` skips the cases found there (or in ``metrics.parquet``) except those whose worker died.
* ``series.h5``: one group per case id (``series: decimated`` keeps every 10th sample, ``none`` writes
  no file). Workers return the arrays; this process spools each case to ``.series/<id>.npz`` (what a
  resume reads) and, in a fresh run, writes its group into ``.series.partial.h5`` as it comes, renamed
  to ``series.h5`` at the end or on interrupt; where that file cannot be used (a resume onto an earlier
  series.h5, a write that failed) the spooled cases are gathered into ``series.h5`` instead.
* ``manifest.json``: the resolved study, the base trial, versions, git revision, the cases.

Input errors are found by :func:`fingerexo_cli.batch.plan.load_study` before the folder is touched.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Callable

import h5py
import pandas as pd

from fingerexo_cli.batch.cases import Case, canonical_json
from fingerexo_cli.batch.executors import WORKER_DIED, check_executor, make_runner, run_tasks
from fingerexo_cli.batch.plan import StudyPlan, load_study
from fingerexo_cli.batch.progress import case_progress
from fingerexo_cli.batch.stop import StopOnSigint
from fingerexo_cli.batch.worker import CaseOutcome, CaseTask
from fingerexo_cli.errors import OutputError, SpecError
from fingerexo_cli.io.store import (Journal, claimed_folder, read_case_series, read_journal, read_series,
                                    write_case_series, write_group, write_manifest, write_series, write_table)
from fingerexo_cli.names import SeriesMode, TrialStatus

SERIES_MODES = tuple(SeriesMode)
METRICS_FILE = "metrics.parquet"
SERIES_FILE = "series.h5"
MANIFEST_FILE = "manifest.json"
JOURNAL_FILE = ".journal.jsonl"
SPOOL_DIR = ".series"
PARTIAL_SERIES_FILE = ".series.partial.h5"    # series.h5 while a fresh run writes it (renamed at the end)
FLUSH_EVERY_S = 5.0
DONE_STATUSES = tuple(TrialStatus)
COUNTED_ALWAYS = ("ok", "infeasible", "error")     # printed even at 0; reserve_limited where it occurs


@dataclass
class StudySummary:
    """What a run did: ``n_skipped`` cases were already done (resume), ``n_run`` finished now."""

    out_dir: Path
    n_cases: int
    n_skipped: int
    n_run: int
    counts: dict[str, int]
    interrupted: bool
    wall_s: float
    files: list[Path] = field(default_factory=list)

    @property
    def n_missing(self) -> int:
        return self.n_cases - sum(self.counts.values())


def case_row(case: Case, outcome: CaseOutcome) -> dict:
    """The metrics.parquet row of a finished case."""
    metrics = dict(outcome.metrics)
    row = {"case_id": case.case_id, **case.params,
           "status": metrics.pop("status", "error"), "reason": metrics.pop("reason", "")}
    row.update(metrics)
    row.setdefault("wall_s", outcome.case_wall_s)
    row["case_wall_s"] = outcome.case_wall_s
    row["bounded"] = ",".join(case.bounded)
    return row


def is_complete(row: dict) -> bool:
    """Done for --resume: any status except an error because the worker died (worth running again)."""
    return row.get("status") in DONE_STATUSES and not (
        row.get("status") == "error" and str(row.get("reason", "")).startswith(WORKER_DIED))


class StudyResults:
    """The output folder of one study: rows by case id, the journal, the series spool, the files."""

    def __init__(self, out: Path, plan: StudyPlan, series_mode: str, resume: bool):
        """Reads what an earlier run left (``resume``) but writes nothing until :meth:`open`."""
        self.out = Path(out)
        self.plan = plan
        self.series_mode = series_mode
        self.resume = resume
        self.order = {case.case_id: k for k, case in enumerate(plan.cases)}
        self.rows: dict[str, dict] = {}
        self._counts = {status: 0 for status in COUNTED_ALWAYS}
        self.journal: Journal | None = None
        self.partial: h5py.File | None = None           # series.h5 as it grows (a fresh run; see add)
        self._in_partial: set[str] = set()
        self.notes: list[str] = []                      # what reading the earlier run had to repair
        if resume and self.out.is_dir():
            self._load_previous()
        for row in self.rows.values():
            self._counts[row["status"]] = self._counts.get(row["status"], 0) + 1
        self.last_flush = time.monotonic()

    def open(self) -> None:
        """Start writing: a fresh run first removes the results of an earlier one."""
        self.out.mkdir(parents=True, exist_ok=True)
        if not self.resume:
            self._clear()
        self.journal = Journal(self.out / JOURNAL_FILE, fresh=not self.resume)
        if self.series_mode != "none" and not (self.out / SERIES_FILE).is_file():
            with contextlib.suppress(OSError):
                self.partial = h5py.File(self.out / PARTIAL_SERIES_FILE, "w")

    def _write_partial(self, case: Case, outcome: CaseOutcome) -> None:
        """The case's group into the growing series file, while the workers run (instead of all groups
        after the last case: the 2592-case grid spent 45 s there). The spooled .npz stays the record a
        resume reads; a failure here only drops the growing file (the groups are gathered from the spool)."""
        if self.partial is None:
            return
        try:
            write_group(self.partial, case.case_id, outcome.series, outcome.attrs, case.params)
            self._in_partial.add(case.case_id)
        except Exception:             # a full disk, a name h5py refuses: fall back to gathering at the end
            self._drop_partial()

    def _drop_partial(self) -> None:
        if self.partial is not None:
            with contextlib.suppress(Exception):
                self.partial.close()
            self.partial = None
        (self.out / PARTIAL_SERIES_FILE).unlink(missing_ok=True)

    @property
    def spool(self) -> Path:
        return self.out / SPOOL_DIR

    def _clear(self) -> None:
        for name in (METRICS_FILE, SERIES_FILE, JOURNAL_FILE, PARTIAL_SERIES_FILE):
            (self.out / name).unlink(missing_ok=True)
        shutil.rmtree(self.spool, ignore_errors=True)

    def _stored_series(self) -> set[str]:
        names = {p.stem for p in self.spool.glob("*.npz")} if self.spool.is_dir() else set()
        if (self.out / SERIES_FILE).is_file():

            with h5py.File(self.out / SERIES_FILE, "r") as f:
                names |= set(f.keys())
        return names

    def _load_previous(self) -> None:
        """Rows of an earlier run of this study: the journal (last line per case wins), then
        metrics.parquet for cases the journal lacks. A row whose series went missing is run again."""
        records: dict[str, dict] = {}
        parquet = self.out / METRICS_FILE
        journal = read_journal(self.out / JOURNAL_FILE)
        if parquet.is_file():
            try:
                table = pd.read_parquet(parquet)
            except Exception as exc:           # pyarrow's ArrowInvalid, OSError: a truncated or foreign file
                if not journal:
                    raise OutputError(f"{parquet}: unreadable ({type(exc).__name__}) and the journal beside it "
                                      "holds no case to rebuild it from; run without --resume to start "
                                      "afresh") from None
                self.notes.append(f"{parquet}: unreadable ({type(exc).__name__}); rebuilt from the journal "
                         f"({len(journal)} cases), the rest run again")
                table = pd.DataFrame({"case_id": []})
            for row in table.to_dict("records"):
                records[str(row["case_id"])] = {"row": row, "series": False}
        for record in journal:
            row = record.get("row") or {}
            if "case_id" in row:
                records[str(row["case_id"])] = record
        stored = self._stored_series()
        for case_id, record in records.items():
            if case_id not in self.order or not is_complete(record["row"]):
                continue
            if record.get("series") and case_id not in stored:
                continue
            self.rows[case_id] = record["row"]

    def add(self, case: Case, outcome: CaseOutcome) -> dict:
        row = case_row(case, outcome)
        with_series = bool(outcome.series) and self.series_mode != "none"
        if with_series:
            write_case_series(self.spool, case.case_id, outcome.series, outcome.attrs)
        self.journal.append({"row": row, "series": with_series})
        self.rows[case.case_id] = row
        if with_series:                       # only a journalled case enters the growing file
            self._write_partial(case, outcome)
        self._counts[row["status"]] = self._counts.get(row["status"], 0) + 1
        if time.monotonic() - self.last_flush >= FLUSH_EVERY_S:
            self.flush()
        return row

    def flush(self) -> None:
        """Rewrite metrics.parquet (atomically) with every row so far, in case order."""
        rows = [self.rows[k] for k in sorted(self.rows, key=self.order.__getitem__)]
        if rows:
            write_table(self.out / METRICS_FILE, rows)
        if self.journal is not None:
            self.journal.sync()
        self.last_flush = time.monotonic()

    def write_series_file(self) -> Path | None:
        """Gather the spooled cases and those of an earlier series.h5 into series.h5, in case order (the
        growing file of a fresh run, where it holds every spooled case, is that file already)."""
        old = self.out / SERIES_FILE
        if self.partial is not None:
            spooled = {p.stem for p in self.spool.glob("*.npz")} if self.spool.is_dir() else set()
            complete = spooled <= self._in_partial <= set(self.rows) and not old.is_file()
            try:
                self.partial.close()
            except Exception:
                complete = False
            self.partial = None
            if complete and self._in_partial:
                try:
                    os.replace(self.out / PARTIAL_SERIES_FILE, old)
                except OSError:
                    pass                     # gathered from the spool below, which reports a disk's error
                else:
                    shutil.rmtree(self.spool, ignore_errors=True)
                    return old
            self._drop_partial()
        groups = {}
        old = self.out / SERIES_FILE
        if old.is_file():
            groups.update({k: v for k, v in read_series(old).items() if k in self.rows})
        if self.spool.is_dir():
            for path in self.spool.glob("*.npz"):
                if path.stem in self.rows:
                    groups[path.stem] = read_case_series(path)
        if not groups:
            return None
        ordered = {k: groups[k] for k in sorted(groups, key=self.order.__getitem__)}
        params = {case.case_id: case.params for case in self.plan.cases}
        write_series(old, ordered, {k: params.get(k, {}) for k in ordered})
        shutil.rmtree(self.spool, ignore_errors=True)
        return old

    def counts(self) -> dict[str, int]:
        return dict(self._counts)

    def close(self) -> list[Path]:
        if self.journal is None:
            return []
        self.flush()
        self.journal.close()
        files = [self.out / METRICS_FILE] if self.rows else []
        series = self.write_series_file()
        return files + ([series] if series else [])


def _versions() -> dict[str, str]:
    versions = {}
    for name in ("dask", "distributed"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def study_hash(plan: StudyPlan, series_mode: str) -> str:
    """SHA-1 of what a study's results depend on: the resolved spec (its own ``series`` as written, and the
    series mode the run writes, which ``--series`` may set), the base trial (paths relative to the study's
    folder) and the case ids, in order: a resume after the file's ``series:`` changed is refused, as one
    with another ``--series`` is."""
    spec = plan.spec.model_dump(mode="json") | {"series_written": str(series_mode), "description": None}
    body = {"spec": spec, "base_trial": json.loads(canonical_json(plan.base_trial, plan.folder)),
            "cases": [c.case_id for c in plan.cases]}
    return hashlib.sha1(json.dumps(body, sort_keys=True).encode()).hexdigest()


def recorded_series(out: Path) -> str | None:
    """The series mode an earlier run in ``out`` wrote (``--resume`` without ``--series`` keeps it)."""
    try:
        return json.loads((out / MANIFEST_FILE).read_text())["settings"]["series"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def check_resumable(out: Path, plan: StudyPlan, series_mode: str) -> None:
    """``--resume`` continues only the study that wrote ``out``: a changed study (spec, base trial,
    cases or series mode) is refused with one line instead of mixing two studies' results."""
    manifest = out / MANIFEST_FILE
    if not manifest.is_file():
        return
    try:
        recorded = json.loads(manifest.read_text()).get("study_hash")
    except (OSError, ValueError):
        raise OutputError(f"{manifest}: unreadable; --resume needs the manifest of the run it continues") from None
    if recorded is not None and recorded != study_hash(plan, series_mode):
        raise SpecError(f"{plan.path}: --resume: {out} holds the results of a different study (the study file, "
                        f"its trial, the overrides or the series mode changed); run without --resume to start "
                        f"afresh in that folder, or choose another --out")


def _write_manifest(out: Path, plan: StudyPlan, settings: dict, status: dict) -> Path:
    path = out / MANIFEST_FILE
    cases = [{"case_id": c.case_id, **c.params, "bounded": list(c.bounded)} for c in plan.cases]
    write_manifest(path, plan.spec.model_dump(mode="json"),
                   {"study": str(plan.path), "study_hash": study_hash(plan, settings["series"]),
                    "base_trial": plan.base_trial, "n_cases": len(plan.cases),
                    "settings": settings, "executor_versions": _versions(), **status, "cases": cases})
    return path


def run_study(study_path: Path | str, out_dir: Path | str, workers: int | None = None, executor: str = "process",
              scheduler: str | None = None, resume: bool = False, series: str | None = None,
              progress: bool = True, log: Callable[[str], None] | None = None,
              on_case: Callable[[dict], None] | None = None) -> StudySummary:
    """Run every case of a study into a results folder (``fingerexo sweep``), resumable.

    Writes ``out_dir/metrics.parquet`` (one row per case: ``case_id``, the swept values, ``status``,
    ``reason``, every metric), ``out_dir/series.h5`` (one group per case), ``out_dir/manifest.json`` and the
    journal ``out_dir/.journal.jsonl`` (each case the moment it ends). A case that fails numerically is a
    row with its reason; a worker that dies is restarted and its case retried once.

    Parameters
    ----------
    study_path : Path or str
        Study YAML.
    out_dir : Path or str
        Output folder (a fresh run clears it; ``resume`` continues in it).
    workers : int, optional
        Parallel cases (default: ``os.cpu_count()``; a local Dask cluster's size with ``executor="dask"``).
    executor : {"process", "serial", "dask"}, default ``"process"``
        Where cases run: a process pool, this process, or a Dask cluster.
    scheduler : str, optional
        A running Dask scheduler's address (``tcp://host:8786``) instead of a local cluster.
    resume : bool, default False
        Skip the cases already done in ``out_dir`` (refused if the study changed since).
    series : {"none", "decimated", "full"}, optional
        Overrides the study's ``series`` setting.
    progress : bool, default True
        Show a Rich progress bar.
    log : callable, optional
        Receives one-line messages.
    on_case : callable, optional
        Receives each case's row as it finishes.

    Returns
    -------
    StudySummary
        ``n_cases``, ``n_skipped`` (resumed), ``n_run``, ``counts`` per status, ``interrupted`` (Ctrl-C:
        what finished is written), ``wall_s`` (s) and the files written.

    Raises
    ------
    SpecError
        Bad study YAML, or ``resume`` of a changed study.
    ModelError
        A case's model lacks what its spec names.
    OutputError
        ``out_dir`` unusable or held by another run.

    Examples
    --------
    >>> from fingerexo_cli import run_study
    >>> summary = run_study("configs/smoke.yaml", "results/smoke", workers=2)   # under if __name__ == "__main__"
    >>> summary.counts
    {'ok': 12, 'infeasible': 0, 'error': 0}
    """
    start = time.perf_counter()
    log = log or (lambda message: None)
    check_executor(executor, workers)
    if series is not None and series not in SERIES_MODES:
        raise SpecError(f"--series {series!r}: must be one of {', '.join(SERIES_MODES)}")
    plan = load_study(study_path)                    # every input error is raised here
    out = Path(out_dir)
    series_mode = series or (recorded_series(out) if resume else None) or plan.spec.series
    if resume:
        check_resumable(out, plan, series_mode)
    with claimed_folder(out, "sweep"):
        return _run_claimed(plan, out, series_mode, start, workers, executor, scheduler, resume, progress, log,
                            on_case)


def _run_claimed(plan: StudyPlan, out: Path, series_mode: str, start: float, workers: int | None, executor: str,
                 scheduler: str | None, resume: bool, progress: bool, log: Callable[[str], None],
                 on_case: Callable[[dict], None] | None) -> StudySummary:
    results = StudyResults(out, plan, series_mode, resume)
    skipped = len(results.rows)
    for note in results.notes:
        log(note)
    if resume:
        log(f"resume: {skipped} of {len(plan.cases)} cases already done in {out}, skipped")
    tasks = [CaseTask(case_id=case.case_id, trial=trial, source=f"{plan.path} (case {case.case_id})",
                      series=series_mode, time_limit_s=plan.spec.time_limit_s)
             for case, trial in zip(plan.cases, plan.trials) if case.case_id not in results.rows]
    runner = make_runner(executor, workers, scheduler) if tasks else None   # e.g. a bad --scheduler: still untouched
    settings = {"executor": executor, "workers": runner.capacity if runner else workers, "scheduler": scheduler,
                "series": series_mode, "time_limit_s": plan.spec.time_limit_s}
    cases = {case.case_id: case for case in plan.cases}
    n_run = 0
    finished = not tasks

    def on_outcome(outcome: CaseOutcome) -> None:
        nonlocal n_run
        row = results.add(cases[outcome.case_id], outcome)
        n_run += 1
        if on_case is not None:
            on_case(row)
        counts = results.counts()
        bar.update(bar_task, advance=1, counts=" ".join(f"{k} {v}" for k, v in counts.items() if v))

    bar, bar_task = case_progress(len(plan.cases), skipped, progress and bool(tasks))
    with StopOnSigint() as stop:
        try:
            results.open()
            _write_manifest(out, plan, settings, {"complete": False})
            if runner is not None:
                with bar:
                    finished = run_tasks(runner, tasks, on_outcome, stop.event.is_set)
        finally:
            stop.hold()
            if runner is not None and finished:
                runner.close()
            elif runner is not None:
                runner.kill()
            files = results.close()
            counts = results.counts()
            wall_s = time.perf_counter() - start
            files.append(_write_manifest(out, plan, settings, {
                "complete": len(results.rows) == len(plan.cases), "interrupted": not finished,
                "counts": counts, "wall_s": wall_s}))
    return StudySummary(out_dir=out, n_cases=len(plan.cases), n_skipped=skipped, n_run=n_run, counts=counts,
                        interrupted=not finished, wall_s=wall_s, files=files)
