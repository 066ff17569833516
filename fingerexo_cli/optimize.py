"""Design optimisation (``fingerexo optimize OPT.yaml``): Optuna ask/tell over dotted trial fields, each batch
of candidates evaluated in parallel on the study executors (:mod:`fingerexo_cli.executors`).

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

:func:`load_base` and :class:`Evaluator` are shared with :mod:`fingerexo_cli.sensitivity`.
"""

from __future__ import annotations

import copy
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from fingerexo_cli.errors import FingerexoError, SpecError
from fingerexo_cli.executors import EXECUTORS, make_runner, run_tasks
from fingerexo_cli.spec.cases import case_id_of, format_params, set_path
from fingerexo_cli.spec.load import describe_validation_error, read_yaml, trial_from_dict
from fingerexo_cli.store import write_manifest, write_table
from fingerexo_cli.worker import CaseOutcome, CaseTask

METRICS_FILE = "metrics.parquet"
MANIFEST_FILE = "manifest.json"
MAX_EVALUATIONS = 100_000
MAX_REPEATS = 200           # consecutive candidates that are already rows before the space counts as exhausted
# Columns of a finished case that are not metrics of the model (not allowed in objective or constraints).
NOT_METRICS = ("status", "reason")


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Variable(Strict):
    """Search interval of one dotted trial field, in that field's unit (k1-k4: N/m; misalignment_mm: mm)."""

    low: float = Field(description="lower bound (the field's unit)")
    high: float = Field(description="upper bound, > low")
    step: float | None = Field(None, description="grid step from low (optional; default continuous)", gt=0)
    log: bool = Field(False, description="sample on a log scale (low > 0; not with step)")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.high > self.low:
            raise ValueError(f"high ({self.high:g}) must be > low ({self.low:g})")
        if self.log and (self.low <= 0 or self.step is not None):
            raise ValueError("log needs low > 0 and no step")
        return self


class Target(Strict):
    """A metric's target value: the term weight * ((metric - value) / value)^2 (squared relative error)."""

    value: float = Field(description="target value (the metric's unit), not 0")
    weight: float = Field(1.0, description="weight of the squared relative error", ge=0)

    @model_validator(mode="after")
    def _nonzero(self):
        if self.value == 0 or not math.isfinite(self.value):
            raise ValueError(f"value must be finite and not 0, got {self.value}")
        return self


class Objective(Strict):
    """Weighted sum of metric columns (``finger_angle_error_deg``, ``joint_reaction_N``, ``mean_force_N_TE``...)
    plus weighted squared relative errors to target values (calibration)."""

    terms: dict[str, float] = Field(default_factory=dict, description="metric column -> weight")
    targets: dict[str, Target] = Field(default_factory=dict,
                                       description="metric column -> {value, weight}: weight ((m - value)/value)^2")
    direction: Literal["minimize", "maximize"] = Field("minimize", description="minimize or maximize the sum")

    @model_validator(mode="after")
    def _some_term(self):
        if not self.terms and not self.targets:
            raise ValueError("an objective needs terms or targets")
        if self.targets and self.direction != "minimize":
            raise ValueError("targets are squared errors: direction must be minimize")
        return self

    def value(self, metrics: dict) -> float:
        total = sum(w * _number(metrics.get(m)) for m, w in self.terms.items())
        for m, t in self.targets.items():
            total += t.weight * ((_number(metrics.get(m)) - t.value) / t.value) ** 2
        return total


class Constraint(Strict):
    """``min <= metric <= max`` (either bound may be left out)."""

    metric: str = Field(description="metric column, e.g. reserve_ratio")
    min: float | None = Field(None, description="lower limit (the metric's unit)")
    max: float | None = Field(None, description="upper limit (the metric's unit)")

    @model_validator(mode="after")
    def _some_bound(self):
        if self.min is None and self.max is None:
            raise ValueError("a constraint needs min or max")
        if self.min is not None and self.max is not None and self.max < self.min:
            raise ValueError(f"max ({self.max:g}) must be >= min ({self.min:g})")
        return self


class TrialBasedSpec(Strict):
    """Fields shared by optimisation and sensitivity files: the base trial and its edits."""

    description: str | None = Field(None, description="free text")
    trial: str | dict[str, Any] = Field(description="trial YAML path (relative to this file's folder) or an "
                                                    "inline mapping of trial fields")
    overrides: list[str] = Field(default_factory=list, description="KEY=VALUE edits of the base trial")


class OptimizeSpec(TrialBasedSpec):
    """A design optimisation: base trial, variables with bounds, objective, constraints, budget."""

    variables: dict[str, Variable] = Field(min_length=1, description="dotted trial path -> {low, high[, step, log]}")
    objective: Objective
    constraints: list[Constraint] = Field(default_factory=list, description="limits on metric columns")
    require_ok: bool = Field(True, description="a candidate whose status is not 'ok' is infeasible")
    penalty: float = Field(1e6, description="score of an infeasible candidate (plus its total violation); "
                                            "must exceed every feasible objective")
    n_trials: int = Field(description="number of evaluations", ge=1, le=MAX_EVALUATIONS)
    seed: int = Field(0, description="seed of the sampler", ge=0)
    sampler: Literal["tpe", "random"] = Field("tpe", description="tpe (Optuna TPE) or random")
    n_startup_trials: int = Field(10, description="random evaluations before TPE models the results", ge=1)
    initial_design: Literal["random", "corners"] = Field(
        "random", description="corners: evaluate the box's 2^d corners and its centre first (d <= 8), then the "
                              "sampler (designs are often best on a bound)")
    refine_fraction: float = Field(0.0, description="share of n_trials spent on a compass search around the "
                                                    "best design after the sampler (0: none)", ge=0, lt=1)
    refine_step: float = Field(0.1, description="first compass step, as a fraction of each variable's range; "
                                                "halved after a round without improvement", gt=0, le=0.5)
    time_limit_s: float = Field(60.0, description="per-evaluation wall-clock limit, s", gt=0, le=86400)

    @model_validator(mode="after")
    def _paths(self):
        for name in self.variables:
            if not name or any(not part for part in name.split(".")):
                raise ValueError(f"variables: '{name}' is not a dotted trial path")
        return self


# --- shared with fingerexo_cli.sensitivity -------------------------------------------------------------


def validate_spec(model_cls, path: Path):
    try:
        return model_cls.model_validate(read_yaml(path))
    except ValidationError as exc:
        raise SpecError(describe_validation_error(path, exc)) from None


def load_base(spec, path: Path) -> dict[str, Any]:
    """The base trial mapping of a spec with ``trial`` and ``overrides`` fields (as a study's), checked on
    its own and with the overrides: fields, model file, the names the model must have."""
    from fingerexo_cli.spec.study import _check_raw_trial, _check_trial, _raw_trial, _with_overrides

    raw, raw_source = _raw_trial(spec, path)
    _check_raw_trial(spec, path, raw, raw_source)
    base = _with_overrides(spec, path, raw)
    _check_trial(base, f"{path} (overrides)", path.parent)
    return base


def trial_with(base: dict[str, Any], params: dict[str, Any], path: Path, section: str) -> dict[str, Any]:
    trial = copy.deepcopy(base)
    for name, value in params.items():
        set_path(trial, name, value, f"{path}: field '{section}.{name}'")
    return trial


def check_corners(base: dict[str, Any], bounds: dict[str, tuple[float, float]], path: Path, section: str) -> None:
    """Every parameter at its low, then its high bound, must make a valid trial (all fields are boxes)."""
    from fingerexo_cli.spec.study import check_trial_against_model

    for label, index in (("low", 0), ("high", 1)):
        params = {name: float(b[index]) for name, b in bounds.items()}
        source = f"{path} ({section} at their {label} bounds: {format_params(params)})"
        trial = trial_from_dict(trial_with(base, params, path, section), source, path.parent)
        if index == 0:
            check_trial_against_model(trial, source)


def metric_names(base: dict[str, Any], path: Path) -> set[str] | None:
    """The metric columns a trial of this model produces (a 0.02 s probe run); None if the probe failed."""
    from fingerexo_cli.trial import run_trial

    probe = copy.deepcopy(base)
    probe.setdefault("trajectory", {})["duration_s"] = 0.02
    try:
        metrics = run_trial(trial_from_dict(probe, f"{path} (probe)", path.parent), source=f"{path} (probe)",
                            want_series=False).metrics
    except FingerexoError:
        raise
    except Exception:   # noqa: BLE001 - a numerical failure of the probe: the real runs will report it
        return None
    if metrics.get("status") == "error":
        return None
    return set(metrics) - set(NOT_METRICS) | {"case_wall_s"}


def check_metrics(names: list[tuple[str, str]], known: set[str] | None, path: Path) -> None:
    """``names``: (field, metric) pairs; each metric must be a column of a trial's metrics."""
    if known is None:
        return
    for where, metric in names:
        if metric not in known:
            close = sorted(k for k in known if k.split("_")[0] == metric.split("_")[0])[:6]
            hint = f" (e.g. {', '.join(close)})" if close else ""
            raise SpecError(f"{path}: field '{where}': unknown metric '{metric}'{hint}")


def install_stop_handler():
    from fingerexo_cli.study import _StopOnSigint

    return _StopOnSigint()


class Evaluator:
    """Runs batches of (case id, trial mapping) on one runner kept for the whole run."""

    def __init__(self, executor: str, workers: int | None, path: Path, time_limit_s: float,
                 stop: Callable[[], bool]):
        if executor not in EXECUTORS:
            raise SpecError(f"--executor {executor!r}: must be one of {', '.join(EXECUTORS)}")
        if workers is not None and workers < 1:
            raise SpecError(f"--workers {workers}: must be at least 1")
        self.executor, self.workers, self.path, self.time_limit_s = executor, workers, path, time_limit_s
        self.stop = stop
        self.runner = None
        self.finished = True

    @property
    def capacity(self) -> int:
        return self._runner().capacity

    def _runner(self):
        if self.runner is None:
            self.runner = make_runner(self.executor, self.workers)
        return self.runner

    def run(self, cases: list[tuple[str, dict]], on_outcome: Callable[[CaseOutcome], None]) -> bool:
        """Evaluate every case (``on_outcome`` as each finishes); False when stopped (the rest get none)."""
        from fingerexo_cli.worker import error_outcome

        tasks = []
        for case_id, trial in cases:
            source = f"{self.path} (case {case_id})"
            try:
                spec = trial_from_dict(trial, source, self.path.parent)
            except FingerexoError as exc:          # an invalid candidate is an error row, not a dead run
                on_outcome(error_outcome(case_id, str(exc)))
                continue
            tasks.append(CaseTask(case_id=case_id, trial=spec, source=source, series="none",
                                  time_limit_s=self.time_limit_s))
        if not tasks:
            return True
        runner = self._runner()
        self.finished = run_tasks(runner, tasks, on_outcome, self.stop)
        if not self.finished:
            self.runner = None          # run_tasks killed it
        return self.finished

    def close(self) -> None:
        if self.runner is not None:
            self.runner.close()
            self.runner = None


def progress_bar(total: int, done: int, enabled: bool, label: str = "evaluations"):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    progress = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                        TextColumn("{task.fields[note]}"), console=Console(stderr=True), disable=not enabled)
    task = progress.add_task(label, total=total, completed=done, note="")
    return progress, task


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
    spec = validate_spec(OptimizeSpec, path)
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


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def evaluate_row(spec: OptimizeSpec, metrics: dict) -> dict:
    """objective, feasible, violation and score of one finished case's metrics."""
    objective = spec.objective.value(metrics)
    violation = 0.0
    for c in spec.constraints:
        value = _number(metrics.get(c.metric))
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
    return {"objective": objective, "score": float(score), "feasible": bool(feasible), "violation": violation}


def _distributions(spec: OptimizeSpec):
    from optuna.distributions import FloatDistribution

    return {name: FloatDistribution(v.low, v.high, step=v.step, log=v.log) for name, v in spec.variables.items()}


def _sampler(spec: OptimizeSpec, n_done: int):
    import optuna

    seed = int(np.random.SeedSequence([spec.seed, n_done]).generate_state(1)[0])
    if spec.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # multivariate / constant_liar are "experimental"
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=max(0, spec.n_startup_trials - n_done),
                                          multivariate=True, constant_liar=True)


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
    import json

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
    import itertools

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


def run_optimization(config: Path | str, out_dir: Path | str, workers: int | None = None, executor: str = "process",
                     resume: bool = False, n_trials: int | None = None, progress: bool = True,
                     log: Callable[[str], None] | None = None, on_row: Callable[[dict], None] | None = None,
                     should_stop: Callable[[], bool] | None = None) -> OptimizeSummary:
    """Optimise the design of ``config`` into ``out_dir`` (see the module docstring). Batches of
    ``workers`` candidates (the runner's capacity) run in parallel; Ctrl-C (or ``should_stop()``) stops
    after keeping what finished, and ``--resume`` continues."""
    import optuna

    start = time.perf_counter()
    log = log or (lambda message: None)
    plan = load_optimization(config, n_trials)            # every input error is raised here
    spec, path, out = plan.spec, plan.path, Path(out_dir)
    rows = _previous_rows(out, plan) if resume else []
    n_previous = len(rows)
    if resume:
        log(f"resume: {n_previous} evaluations already done in {out}, told to the sampler")
    distributions = _distributions(spec)
    names = list(spec.variables)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=_sampler(spec, n_previous))
    by_id: dict[str, dict] = {}
    for row in rows:
        by_id[str(row["case_id"])] = row
        study.add_trial(optuna.trial.create_trial(params={n: float(row[n]) for n in names},
                                                  distributions=distributions, value=float(row["score"])))
    if spec.initial_design == "corners" and not rows:
        for point in _corners_and_centre(spec):
            study.enqueue_trial(point, skip_if_exists=False)
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        (out / METRICS_FILE).unlink(missing_ok=True)
    settings = {"executor": executor, "workers": workers, "resume": resume}
    write_manifest(out / MANIFEST_FILE, spec.model_dump(mode="json"),
                   {"config": str(path), "base_trial": plan.base_trial, "settings": settings, "complete": False})
    exhausted = False
    finished = True
    root = path.parent
    compass = CompassSearch(spec) if spec.refine_fraction > 0 else None
    refine_from = int(round((1.0 - spec.refine_fraction) * spec.n_trials))

    def flush() -> None:
        if rows:
            write_table(out / METRICS_FILE, rows)

    with install_stop_handler() as stop:
        stop_requested = (lambda: stop.event.is_set() or bool(should_stop and should_stop()))
        evaluator = Evaluator(executor, workers, path, spec.time_limit_s, stop_requested)
        bar, bar_task = progress_bar(spec.n_trials, min(n_previous, spec.n_trials),
                                     progress and n_previous < spec.n_trials)
        try:
            with bar:
                while len(rows) < spec.n_trials and not stop_requested():
                    size = min(evaluator.capacity, spec.n_trials - len(rows))
                    batch: dict[str, tuple[Any, dict, dict]] = {}
                    repeats = 0
                    while len(batch) < size:
                        if compass is not None and len(rows) >= refine_from and best_row(rows) is not None:
                            proposal = compass.next(best_row(rows))
                            if proposal is not None:
                                study.enqueue_trial(proposal, skip_if_exists=False)
                        candidate = study.ask(distributions)
                        params = {n: float(candidate.params[n]) for n in names}
                        trial = trial_with(plan.base_trial, params, path, "variables")
                        case_id = case_id_of(trial, root)
                        if case_id in by_id or case_id in batch:
                            if case_id in by_id:
                                study.tell(candidate, by_id[case_id]["score"])
                            else:
                                study.tell(candidate, state=optuna.trial.TrialState.FAIL)
                            repeats += 1
                            if repeats >= MAX_REPEATS:
                                exhausted = True
                                break
                            continue
                        repeats = 0
                        batch[case_id] = (candidate, params, trial)
                    if not batch:
                        break

                    def on_outcome(outcome: CaseOutcome) -> None:
                        candidate, params, _ = batch.pop(outcome.case_id)
                        metrics = dict(outcome.metrics)
                        row = {"eval": len(rows), "case_id": outcome.case_id, **params,
                               **evaluate_row(spec, metrics), "status": metrics.pop("status", "error"),
                               "reason": metrics.pop("reason", "")}
                        row.update({k: v for k, v in metrics.items() if k not in row})
                        row["case_wall_s"] = outcome.case_wall_s
                        rows.append(row)
                        by_id[outcome.case_id] = row
                        study.tell(candidate, row["score"])
                        best = best_row(rows)
                        bar.update(bar_task, advance=1, note=f"best {best['objective']:.5g}"
                                   + ("" if best["feasible"] else " (infeasible)"))
                        if on_row is not None:
                            on_row(row)

                    finished = evaluator.run([(cid, item[2]) for cid, item in batch.items()], on_outcome)
                    for candidate, _, _ in batch.values():      # stopped: these got no outcome
                        study.tell(candidate, state=optuna.trial.TrialState.FAIL)
                    flush()
                    if exhausted or not finished:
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
                            "exhausted": exhausted, "n_evaluations": len(rows), "wall_s": wall_s,
                            "best": best})
    if exhausted:
        log(f"the search space is exhausted: {MAX_REPEATS} candidates in a row were evaluated already")
    files = [out / METRICS_FILE] if rows else []
    return OptimizeSummary(out_dir=out, n_trials=spec.n_trials, n_previous=n_previous, n_run=len(rows) - n_previous,
                           best=best, interrupted=interrupted, exhausted=exhausted, wall_s=wall_s, rows=rows,
                           files=files + [out / MANIFEST_FILE])


def best_table(summary: OptimizeSummary, spec_path: Path | str):
    """A rich table of the best design: variables, objective and its terms, constraint metrics."""
    from rich.table import Table

    plan_spec = validate_spec(OptimizeSpec, Path(spec_path))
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
