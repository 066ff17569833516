"""Design optimisation (``fingerexo optimize OPT.yaml``): Optuna ask/tell over dotted trial fields, each batch
of candidates evaluated in parallel on the study executors (:mod:`fingerexo_cli.batch.executors`).

An optimisation YAML::

    trial: healthy.yaml                  # trial YAML (relative to this file) or an inline mapping, like studies
    overrides: [trajectory.duration_s=2]
    variables:                           # dotted trial path -> bounds (the field's unit; k1-k4 in N/m)
      k3: {low: 250, high: 1000}
      misalignment_mm: {low: 2, high: 8, step: 0.5}
    objective:                           # weighted sum of metric columns, minimised (or maximised)
      terms: {finger_angle_error_deg: 1.0, joint_reaction_N: 0.1}
    constraints:                         # a candidate that violates one is infeasible: it scores `penalty`
      - {metric: reserve_ratio, max: 0.05}
    require_ok: true                     # status must be 'ok' (default)
    n_trials: 100                        # evaluations
    seed: 0

Output folder: ``metrics.parquet`` (one row per evaluation in the order the results arrived: ``eval``,
``case_id``, one column per variable, ``objective``, ``score`` (what the sampler minimised: the
objective, negated when maximising, or ``penalty + violation`` when infeasible), ``feasible``,
``violation``, ``status``, ``reason``, every metric, ``case_wall_s``), rewritten atomically after every
batch; and ``manifest.json``. ``--resume`` reloads the rows, tells them to a fresh sampler (seeded with
the seed and the number of rows, so it does not replay the first run's random start) and continues to
``n_trials``; a candidate whose case id is already a row is told its stored score and never run again.

The spec models are in :mod:`fingerexo_cli.config.optimise`; the base-trial checks
(:mod:`fingerexo_cli.batch.plan`) and the evaluator (:mod:`fingerexo_cli.batch.evaluate`) are the batch
layer's, shared with :mod:`fingerexo_cli.workflows.sensitivity`.
"""

from __future__ import annotations

import itertools
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import optuna
import pandas as pd
from optuna.distributions import FloatDistribution
from rich.table import Table

from fingerexo_cli.batch.cases import case_id_of
from fingerexo_cli.batch.evaluate import Evaluator
from fingerexo_cli.batch.plan import check_corners, check_metrics, load_base, metric_names, trial_with
from fingerexo_cli.batch.progress import count_progress
from fingerexo_cli.batch.stop import StopOnSigint
from fingerexo_cli.batch.worker import CaseOutcome
from fingerexo_cli.config.base import load_yaml_as
from fingerexo_cli.config.optimise import OptimizeSpec, metric_number
from fingerexo_cli.errors import SpecError
from fingerexo_cli.io.store import claimed_folder, write_manifest, write_table

METRICS_FILE = "metrics.parquet"
MANIFEST_FILE = "manifest.json"
MAX_REPEATS = 200           # consecutive candidates that are already rows before the space counts as exhausted


# --- optimisation ---------------------------------------------------------------------------------------


@dataclass
class OptimizePlan:
    path: Path
    spec: OptimizeSpec
    base_trial: dict[str, Any]


@dataclass
class OptimizeSummary:
    out_dir: Path
    n_trials: int
    n_previous: int
    n_run: int
    best: dict | None
    interrupted: bool
    exhausted: bool
    wall_s: float
    rows: list[dict] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


def load_optimization(path: Path | str, n_trials: int | None = None) -> OptimizePlan:
    """Read and validate an optimisation YAML (``n_trials`` overrides its budget). Raises SpecError."""
    path = Path(path)
    spec = load_yaml_as(OptimizeSpec, path)
    if n_trials is not None:
        if n_trials < 1:
            raise SpecError(f"--n-trials {n_trials}: must be at least 1")
        spec = spec.model_copy(update={"n_trials": n_trials})
    base = load_base(spec, path)
    check_corners(base, {k: (v.low, v.high) for k, v in spec.variables.items()}, path, "variables")
    used = [(f"objective.terms.{m}", m) for m in spec.objective.terms]
    used += [(f"objective.targets.{m}", m) for m in spec.objective.targets]
    used += [(f"constraints.{k}.metric", c.metric) for k, c in enumerate(spec.constraints)]
    check_metrics(used, metric_names(base, path), path)
    return OptimizePlan(path=path, spec=spec, base_trial=base)


def evaluate_row(spec: OptimizeSpec, metrics: dict, params: dict | None = None) -> dict:
    """objective, feasible, violation and score of one finished case's metrics (``params``: its
    variables' values, for the objective's priors)."""
    objective = spec.objective.value(metrics, params)
    violation = 0.0
    for c in spec.constraints:
        value = metric_number(metrics.get(c.metric))
        if not math.isfinite(value):
            violation += 1.0
            continue
        if c.max is not None and value > c.max:
            violation += (value - c.max) / max(abs(c.max), 1e-12)
        if c.min is not None and value < c.min:
            violation += (c.min - value) / max(abs(c.min), 1e-12)
    status_ok = metrics.get("status") == "ok" or not spec.require_ok
    feasible = status_ok and violation == 0.0 and math.isfinite(objective)
    if feasible:
        score = objective if spec.objective.direction == "minimize" else -objective
    else:
        score = spec.penalty + violation + (0.0 if status_ok else 1.0)
    return {"objective": objective, "score": float(score), "feasible": bool(feasible), "violation": violation,
            "prior_term": spec.objective.prior_value(params or {})}


def _distributions(spec: OptimizeSpec):
    return {name: FloatDistribution(v.low, v.high, step=v.step, log=v.log) for name, v in spec.variables.items()}


def _sampler(spec: OptimizeSpec, n_done: int):
    seed = int(np.random.SeedSequence([spec.seed, n_done]).generate_state(1)[0])
    if spec.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if spec.sampler == "cmaes":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return optuna.samplers.CmaEsSampler(x0=cmaes_start(spec), seed=seed, n_startup_trials=0,
                                                warn_independent_sampling=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # multivariate / constant_liar are "experimental"
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=max(0, spec.n_startup_trials - n_done),
                                          multivariate=True, constant_liar=True)


def cmaes_start(spec: OptimizeSpec) -> dict[str, float]:
    """CMA-ES's mean at the start: each variable's prior centre (the regularised objective's own
    minimum when the targets say nothing), else the middle of its bounds."""
    start = {}
    for name, v in spec.variables.items():
        prior = spec.objective.priors.get(name)
        start[name] = float(min(max(prior.mean, v.low), v.high)) if prior is not None else 0.5 * (v.low + v.high)
    return start


class CompassSearch:
    """Pattern search around the incumbent (Kolda, Lewis & Torczon 2003): each round proposes the best
    design moved by +-step along every variable (clipped to the bounds, snapped to a variable's step);
    a round that does not improve on the incumbent halves the steps."""

    def __init__(self, spec: OptimizeSpec):
        self.variables = spec.variables
        self.step = {n: spec.refine_step * (v.high - v.low) for n, v in spec.variables.items()}
        self.queue: list[dict[str, float]] = []
        self.round_best: float | None = None

    def _snap(self, name: str, value: float) -> float:
        v = self.variables[name]
        value = min(max(value, v.low), v.high)
        if v.step is not None:
            value = v.low + round((value - v.low) / v.step) * v.step
            value = min(value, v.high)
        return float(value)

    def next(self, best: dict) -> dict[str, float] | None:
        if not self.queue:
            if self.round_best is not None and best["score"] >= self.round_best:
                self.step = {n: 0.5 * s for n, s in self.step.items()}
            self.round_best = best["score"]
            centre = {n: float(best[n]) for n in self.variables}
            for name in self.variables:
                for sign in (1.0, -1.0):
                    moved = dict(centre)
                    moved[name] = self._snap(name, centre[name] + sign * self.step[name])
                    if moved != centre:
                        self.queue.append(moved)
        return self.queue.pop(0) if self.queue else None


def _problem(spec: OptimizeSpec) -> dict:
    """The parts of a spec that a resumed run must share with the rows it continues."""
    body = spec.model_dump(mode="json")
    return {k: body[k] for k in ("trial", "overrides", "variables", "objective", "constraints", "require_ok",
                                 "penalty")}


def _previous_rows(out: Path, plan: OptimizePlan) -> list[dict]:
    parquet = out / METRICS_FILE
    if not parquet.is_file():
        return []
    manifest = out / MANIFEST_FILE
    if manifest.is_file():
        before = json.loads(manifest.read_text()).get("spec", {})
        now = _problem(plan.spec)
        changed = [k for k in now if k in before and before[k] != now[k]]
        if changed:
            raise SpecError(f"{plan.path}: field '{changed[0]}': differs from the run in {out}; "
                            "use another --out, or drop --resume to start over")
    rows = pd.read_parquet(parquet).to_dict("records")
    rows.sort(key=lambda r: int(r["eval"]))
    return rows


def _corners_and_centre(spec: OptimizeSpec) -> list[dict[str, float]]:
    if len(spec.variables) > 8:
        return []
    names = list(spec.variables)
    corners = [dict(zip(names, c)) for c in itertools.product(*[(v.low, v.high) for v in spec.variables.values()])]
    centre = {}
    for n, v in spec.variables.items():
        half = (v.high - v.low) / 2
        centre[n] = v.low + (round(half / v.step) * v.step if v.step else half)
    return corners + [centre]


def best_row(rows: list[dict]) -> dict | None:
    return min(rows, key=lambda r: r["score"]) if rows else None


class CandidateSearch:
    """The sampler's side of an optimisation: Optuna's study (told every stored row first), the compass
    refinement around the best design, and the case ids already evaluated (a repeat is told its stored
    score and never run again)."""

    def __init__(self, plan: OptimizePlan, rows: list[dict]):
        spec = plan.spec
        self.plan, self.spec = plan, spec
        self.names = list(spec.variables)
        self.distributions = _distributions(spec)
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.study = optuna.create_study(direction="minimize", sampler=_sampler(spec, len(rows)))
        self.by_id: dict[str, dict] = {}
        for row in rows:
            self.by_id[str(row["case_id"])] = row
            self.study.add_trial(optuna.trial.create_trial(params={n: float(row[n]) for n in self.names},
                                                           distributions=self.distributions, value=float(row["score"])))
        if spec.initial_design == "corners" and not rows:
            for point in _corners_and_centre(spec):
                self.study.enqueue_trial(point, skip_if_exists=False)
        self.compass = CompassSearch(spec) if spec.refine_fraction > 0 else None
        self.refine_from = int(round((1.0 - spec.refine_fraction) * spec.n_trials))
        self.exhausted = False

    def ask(self, size: int, rows: list[dict]) -> dict[str, tuple[Any, dict, dict]]:
        """Up to ``size`` new candidates: case id -> (Optuna trial, parameters, trial mapping). Sets
        ``exhausted`` after MAX_REPEATS candidates in a row that were evaluated already."""
        batch: dict[str, tuple[Any, dict, dict]] = {}
        repeats = 0
        while len(batch) < size:
            if self.compass is not None and len(rows) >= self.refine_from and best_row(rows) is not None:
                proposal = self.compass.next(best_row(rows))
                if proposal is not None:
                    self.study.enqueue_trial(proposal, skip_if_exists=False)
            candidate = self.study.ask(self.distributions)
            params = {n: float(candidate.params[n]) for n in self.names}
            trial = trial_with(self.plan.base_trial, params, self.plan.path, "variables")
            case_id = case_id_of(trial, self.plan.path.parent)
            if case_id in self.by_id or case_id in batch:
                if case_id in self.by_id:
                    self.study.tell(candidate, self.by_id[case_id]["score"])
                else:
                    self.study.tell(candidate, state=optuna.trial.TrialState.FAIL)
                repeats += 1
                if repeats >= MAX_REPEATS:
                    self.exhausted = True
                    break
                continue
            repeats = 0
            batch[case_id] = (candidate, params, trial)
        return batch

    def tell(self, candidate, row: dict) -> None:
        self.by_id[str(row["case_id"])] = row
        self.study.tell(candidate, row["score"])

    def fail(self, candidates) -> None:
        for candidate in candidates:
            self.study.tell(candidate, state=optuna.trial.TrialState.FAIL)


def evaluation_row(spec: OptimizeSpec, n_eval: int, outcome: CaseOutcome, params: dict[str, float]) -> dict:
    """One row of metrics.parquet: eval, case_id, the variables, objective/score/feasible/violation,
    status, reason, every metric, case_wall_s."""
    metrics = dict(outcome.metrics)
    row = {"eval": n_eval, "case_id": outcome.case_id, **params, **evaluate_row(spec, metrics, params),
           "status": metrics.pop("status", "error"), "reason": metrics.pop("reason", "")}
    row.update({k: v for k, v in metrics.items() if k not in row})
    row["case_wall_s"] = outcome.case_wall_s
    return row


def run_optimization(config: Path | str, out_dir: Path | str, workers: int | None = None, executor: str = "process",
                     resume: bool = False, n_trials: int | None = None, progress: bool = True,
                     log: Callable[[str], None] | None = None, on_row: Callable[[dict], None] | None = None,
                     should_stop: Callable[[], bool] | None = None) -> OptimizeSummary:
    """Optimise a design over dotted trial fields (``fingerexo optimize``; ``fingerexo calibrate`` with targets).

    Optuna's sampler (seeded) proposes batches of ``workers`` candidates within the variables' bounds; each
    batch runs in parallel. Objective: a weighted sum of metric columns (plus calibration targets and priors);
    constraints on metric columns and ``status == ok``; an infeasible candidate scores the spec's ``penalty``.
    Writes ``out_dir/metrics.parquet`` (one row per evaluation, rewritten atomically after every batch) and
    ``out_dir/manifest.json``.

    Parameters
    ----------
    config : Path or str
        Optimisation YAML (``trial``, ``variables``, ``objective``, ``constraints``, ``n_trials``, ``sampler``).
    out_dir : Path or str
        Output folder.
    workers : int, optional
        Candidates per batch, run in parallel (default: ``os.cpu_count()``).
    executor : {"process", "serial"}, default ``"process"``
        Where candidates run.
    resume : bool, default False
        Reload the rows of ``out_dir``, tell them to the sampler and continue (refused for another problem).
    n_trials : int, optional
        Total evaluations (default: the spec's ``n_trials``).
    progress : bool, default True
        Show a Rich progress bar.
    log : callable, optional
        Receives one-line messages.
    on_row : callable, optional
        Receives each evaluation's row.
    should_stop : callable, optional
        Polled between batches; ``True`` stops after keeping what finished (as Ctrl-C does).

    Returns
    -------
    OptimizeSummary
        ``best`` (the best feasible row: its variables, objective and metrics; ``None`` if none was
        feasible), ``n_trials``, ``n_previous`` (resumed), ``n_run``, ``interrupted``, ``exhausted`` (the
        sampler proposed nothing new), ``wall_s`` (s), ``rows`` and the files written.

    Raises
    ------
    SpecError
        Bad YAML, a variable the trial lacks, bounds that do not parse, ``resume`` of another problem.
    OutputError
        ``out_dir`` unusable or held by another run.

    Examples
    --------
    >>> from fingerexo_cli import run_optimization
    >>> summary = run_optimization("configs/optimize_stiffness.yaml", "results/opt", workers=2, n_trials=8)
    >>> summary.n_run, summary.best["feasible"]
    (8, True)
    """
    start = time.perf_counter()
    log = log or (lambda message: None)
    plan = load_optimization(config, n_trials)            # every input error is raised here
    spec, path, out = plan.spec, plan.path, Path(out_dir)
    rows = _previous_rows(out, plan) if resume else []
    n_previous = len(rows)
    if resume:
        log(f"resume: {n_previous} evaluations already done in {out}, told to the sampler")
    search = CandidateSearch(plan, rows)
    with claimed_folder(out, "optimize") as out:
        if not resume:
            (out / METRICS_FILE).unlink(missing_ok=True)
        settings = {"executor": executor, "workers": workers, "resume": resume}
        write_manifest(out / MANIFEST_FILE, spec.model_dump(mode="json"),
                       {"config": str(path), "base_trial": plan.base_trial, "settings": settings, "complete": False})
        finished = True

        def flush() -> None:
            if rows:
                write_table(out / METRICS_FILE, rows)

        with StopOnSigint() as stop:
            stop_requested = (lambda: stop.event.is_set() or bool(should_stop and should_stop()))
            evaluator = Evaluator(executor, workers, path, spec.time_limit_s, stop_requested)
            bar, bar_task = count_progress(spec.n_trials, min(n_previous, spec.n_trials),
                                           progress and n_previous < spec.n_trials)

            def on_outcome(outcome: CaseOutcome) -> None:
                candidate, params, _ = batch.pop(outcome.case_id)
                row = evaluation_row(spec, len(rows), outcome, params)
                rows.append(row)
                search.tell(candidate, row)
                best = best_row(rows)
                bar.update(bar_task, advance=1, note=f"best {best['objective']:.5g}"
                           + ("" if best["feasible"] else " (infeasible)"))
                if on_row is not None:
                    on_row(row)

            try:
                with bar:
                    while len(rows) < spec.n_trials and not stop_requested():
                        batch = search.ask(min(evaluator.capacity, spec.n_trials - len(rows)), rows)
                        if not batch:
                            break
                        finished = evaluator.run([(cid, item[2]) for cid, item in batch.items()], on_outcome)
                        search.fail(candidate for candidate, _, _ in batch.values())   # stopped: no outcome
                        flush()
                        if search.exhausted or not finished:
                            break
            finally:
                stop.hold()
                if finished:
                    evaluator.close()
                flush()
                interrupted = not finished or (stop_requested() and len(rows) < spec.n_trials)
                wall_s = time.perf_counter() - start
                best = best_row(rows)
                write_manifest(out / MANIFEST_FILE, spec.model_dump(mode="json"),
                               {"config": str(path), "base_trial": plan.base_trial, "settings": settings,
                                "complete": len(rows) >= spec.n_trials, "interrupted": interrupted,
                                "exhausted": search.exhausted, "n_evaluations": len(rows), "wall_s": wall_s,
                                "best": best})
        if search.exhausted:
            log(f"the search space is exhausted: {MAX_REPEATS} candidates in a row were evaluated already")
        files = [out / METRICS_FILE] if rows else []
        return OptimizeSummary(out_dir=out, n_trials=spec.n_trials, n_previous=n_previous, n_run=len(rows) - n_previous,
                               best=best, interrupted=interrupted, exhausted=search.exhausted, wall_s=wall_s, rows=rows,
                               files=files + [out / MANIFEST_FILE])


def best_table(summary: OptimizeSummary, spec_path: Path | str):
    """A rich table of the best design: variables, objective and its terms, constraint metrics."""
    plan_spec = load_yaml_as(OptimizeSpec, Path(spec_path))
    best = summary.best
    title = "best design" + ("" if best is None or best["feasible"] else " (NO feasible design found)")
    table = Table(title=f"{title}: {len(summary.rows)} evaluations -> {summary.out_dir}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    if best is None:
        return table

    def fmt(value):
        return f"{value:.6g}" if isinstance(value, (float, np.floating)) else str(value)

    table.add_row("eval / case_id", f"{best['eval']} / {best['case_id']}")
    for name in plan_spec.variables:
        table.add_row(name, fmt(best[name]))
    table.add_row("objective", fmt(best["objective"]))
    for metric, weight in plan_spec.objective.terms.items():
        table.add_row(f"  {weight:g} x {metric}", fmt(best.get(metric)))
    for metric, target in plan_spec.objective.targets.items():
        table.add_row(f"  {metric} (target {target.value:g})", fmt(best.get(metric)))
    for c in plan_spec.constraints:
        limits = " and ".join(s for s in (f">= {c.min:g}" if c.min is not None else "",
                                          f"<= {c.max:g}" if c.max is not None else "") if s)
        table.add_row(f"{c.metric} ({limits})", fmt(best.get(c.metric)))
    table.add_row("status / feasible", f"{best['status']} / {best['feasible']}")
    first = summary.rows[0] if summary.rows else None
    if first is not None:
        table.add_row("first evaluation's objective", fmt(first["objective"]))
    return table
