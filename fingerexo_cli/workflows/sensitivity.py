"""Morris screening (``fingerexo sensitivity SENS.yaml``): how much chosen metrics depend on the model's
assumed values (passive joint properties, misalignment, muscle forces...), each given as a dotted trial
path with bounds. SALib draws ``trajectories`` one-at-a-time paths of ``len(parameters) + 1`` points on a
``levels``-level grid; the points run in parallel on the study executors; SALib's analysis gives, per
parameter and metric, mu* (mean |elementary effect|: overall influence) and sigma (spread of the effects:
interaction or non-linearity). Effects are per change of the parameter over its range's level step, in the
metric's unit, so mu* values are comparable across parameters of one metric.

A sensitivity YAML::

    trial: healthy.yaml
    overrides: [trajectory.duration_s=2]
    parameters:
      joints.pip.stiffness_scale: {low: 0.5, high: 2}
      misalignment_mm: {low: 2, high: 8}
    metrics: [finger_angle_error_deg, joint_reaction_N]
    trajectories: 4
    levels: 4
    seed: 0

Output folder: ``metrics.parquet`` (one row per point: ``point``, ``trajectory``, ``case_id``, one column
per parameter, ``status``, ``reason``, every metric), ``indices.csv`` (``metric``, ``parameter``,
``mu_star``, ``mu_star_conf``, ``mu``, ``sigma``, ``rank`` within the metric, ``n_trajectories`` used) and
``manifest.json``. A trajectory with a failed point (status not ok, or the metric not finite) is left out
of that metric's analysis.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd
from rich.table import Table
from SALib.analyze import morris
from SALib.sample import morris as morris_sample

from fingerexo_cli.batch.cases import case_id_of
from fingerexo_cli.batch.evaluate import Evaluator
from fingerexo_cli.batch.plan import check_corners, check_metrics, load_base, metric_names, trial_with
from fingerexo_cli.batch.progress import count_progress
from fingerexo_cli.batch.stop import StopOnSigint
from fingerexo_cli.batch.worker import CaseOutcome
from fingerexo_cli.config.base import load_yaml_as
from fingerexo_cli.config.sensitivity import SensitivitySpec
from fingerexo_cli.io.store import committed_folder, final_path, write_csv, write_manifest, write_table

METRICS_FILE = "metrics.parquet"
INDICES_FILE = "indices.csv"
MANIFEST_FILE = "manifest.json"


@dataclass
class SensitivityPlan:
    path: Path
    spec: SensitivitySpec
    base_trial: dict[str, Any]
    problem: dict
    points: np.ndarray            # (trajectories x (D + 1), D)


@dataclass
class SensitivitySummary:
    out_dir: Path
    n_points: int
    n_evaluations: int
    counts: dict[str, int]
    indices: pd.DataFrame
    interrupted: bool
    wall_s: float
    files: list[Path] = field(default_factory=list)


def load_sensitivity(path: Path | str) -> SensitivityPlan:
    """Read and validate a sensitivity YAML and draw the Morris points. Raises SpecError."""
    path = Path(path)
    spec = load_yaml_as(SensitivitySpec, path)
    base = load_base(spec, path)
    check_corners(base, {k: (v.low, v.high) for k, v in spec.parameters.items()}, path, "parameters")
    check_metrics([(f"metrics.{k}", m) for k, m in enumerate(spec.metrics)], metric_names(base, path), path)
    problem = {"num_vars": len(spec.parameters), "names": list(spec.parameters),
               "bounds": [[v.low, v.high] for v in spec.parameters.values()]}
    points = morris_sample.sample(problem, N=spec.trajectories, num_levels=spec.levels, seed=spec.seed)
    return SensitivityPlan(path=path, spec=spec, base_trial=base, problem=problem, points=points)


def morris_indices(plan: SensitivityPlan, rows: list[dict]) -> pd.DataFrame:
    """mu*, its confidence half-width, mu, sigma per (metric, parameter); trajectories with a failed
    point are left out of that metric."""
    spec, names = plan.spec, plan.problem["names"]
    width = len(names) + 1
    out = []
    for metric in spec.metrics:
        y = np.array([float(r.get(metric, math.nan)) if r.get("status") == "ok" else math.nan for r in rows])
        keep = [t for t in range(spec.trajectories) if np.all(np.isfinite(y[t * width:(t + 1) * width]))]
        index = np.concatenate([np.arange(t * width, (t + 1) * width) for t in keep]) if keep else np.array([], int)
        if len(keep) >= 1:
            result = morris.analyze(plan.problem, plan.points[index], y[index], num_levels=spec.levels,
                                    print_to_console=False, seed=spec.seed)
            values = {k: np.asarray(result[k], float) for k in ("mu_star", "mu_star_conf", "mu", "sigma")}
        else:
            values = {k: np.full(len(names), math.nan) for k in ("mu_star", "mu_star_conf", "mu", "sigma")}
        order = np.argsort(-np.nan_to_num(values["mu_star"], nan=-np.inf), kind="stable")
        rank = np.empty(len(names), int)
        rank[order] = np.arange(1, len(names) + 1)
        for j, name in enumerate(names):
            ranked = bool(np.isfinite(values["mu_star"][j]))        # no rank where no trajectory could be used
            out.append({"metric": metric, "parameter": name, **{k: float(v[j]) for k, v in values.items()},
                        "rank": float(rank[j]) if ranked else float("nan"), "n_trajectories": len(keep)})
    return pd.DataFrame(out)


def run_sensitivity(config: Path | str, out_dir: Path | str, workers: int | None = None, executor: str = "process",
                    progress: bool = True, log: Callable[[str], None] | None = None) -> SensitivitySummary:
    """Morris screening (SALib) of chosen metrics to assumed model values (``fingerexo sensitivity``).

    The ``trajectories x (parameters + 1)`` points run in parallel (repeated points once). Writes
    ``out_dir/metrics.parquet`` (one row per point), ``out_dir/indices.csv`` (``metric``, ``parameter``,
    ``mu_star``, ``mu_star_conf``, ``mu``, ``sigma``, ``rank``: in the metric's unit per level step) and
    ``out_dir/manifest.json``.

    Parameters
    ----------
    config : Path or str
        Sensitivity YAML (``trial``, ``parameters`` as dotted paths with ``{low, high}``, ``metrics``,
        ``trajectories``, ``levels``, ``seed``).
    out_dir : Path or str
        Output folder.
    workers : int, optional
        Parallel points (default: ``os.cpu_count()``).
    executor : {"process", "serial"}, default ``"process"``
        Where points run.
    progress : bool, default True
        Show a Rich progress bar.
    log : callable, optional
        Receives one-line messages.

    Returns
    -------
    SensitivitySummary
        ``indices`` (a DataFrame as ``indices.csv``), ``n_points``, ``n_evaluations``, ``counts`` per
        status, ``interrupted``, ``wall_s`` (s) and the files written.

    Raises
    ------
    SpecError
        Bad YAML, a parameter path the trial lacks, ``low >= high``.
    OutputError
        ``out_dir`` unusable or held by another run.

    Examples
    --------
    >>> from fingerexo_cli import run_sensitivity
    >>> summary = run_sensitivity("configs/sensitivity.yaml", "results/sensitivity", workers=2)
    >>> list(summary.indices.columns)[:3]
    ['metric', 'parameter', 'mu_star']
    """
    start = time.perf_counter()
    log = log or (lambda message: None)
    plan = load_sensitivity(config)                  # every input error is raised here
    spec, path, out = plan.spec, plan.path, Path(out_dir)
    names = plan.problem["names"]
    width = len(names) + 1
    points = []
    for k, x in enumerate(plan.points):
        params = {n: float(v) for n, v in zip(names, x)}
        trial = trial_with(plan.base_trial, params, path, "parameters")
        points.append((k, params, case_id_of(trial, path.parent), trial))
    unique = {}
    for _, _, case_id, trial in points:
        unique.setdefault(case_id, trial)
    with committed_folder(out, "sensitivity") as out:
        log(f"{len(points)} Morris points ({spec.trajectories} trajectories x {width}), {len(unique)} distinct")
        outcomes: dict[str, dict] = {}
        bar, bar_task = count_progress(len(unique), 0, progress)

        def on_outcome(outcome: CaseOutcome) -> None:
            outcomes[outcome.case_id] = dict(outcome.metrics, case_wall_s=outcome.case_wall_s)
            bar.update(bar_task, advance=1)

        with StopOnSigint() as stop:
            evaluator = Evaluator(executor, workers, path, spec.time_limit_s, stop.event.is_set)
            finished = False
            try:
                with bar:
                    finished = evaluator.run(list(unique.items()), on_outcome)
            finally:
                stop.hold()
                if finished:
                    evaluator.close()
        rows = []
        for k, params, case_id, _ in points:
            metrics = dict(outcomes.get(case_id, {"status": "error", "reason": "not run (interrupted)"}))
            row = {"point": k, "trajectory": k // width, "case_id": case_id, **params,
                   "status": metrics.pop("status", "error"), "reason": metrics.pop("reason", "")}
            row.update({m: v for m, v in metrics.items() if m not in row})
            rows.append(row)
        write_table(out / METRICS_FILE, rows)
        indices = morris_indices(plan, rows)
        write_csv(out / INDICES_FILE, indices, index=False)
        counts: dict[str, int] = {}
        for row in rows:
            counts[row["status"]] = counts.get(row["status"], 0) + 1
        wall_s = time.perf_counter() - start
        write_manifest(out / MANIFEST_FILE, spec.model_dump(mode="json"),
                       {"config": str(path), "base_trial": plan.base_trial, "n_points": len(points),
                        "n_evaluations": len(outcomes), "counts": counts, "interrupted": not finished,
                        "wall_s": wall_s, "settings": {"executor": executor, "workers": workers}})
        return SensitivitySummary(out_dir=final_path(out), n_points=len(points), n_evaluations=len(outcomes), counts=counts,
                                  indices=indices, interrupted=not finished, wall_s=wall_s,
                                  files=[final_path(out / f) for f in (METRICS_FILE, INDICES_FILE, MANIFEST_FILE)])


def ranking_table(summary: SensitivitySummary):
    """A rich table: per metric, the parameters by mu* (largest first), with sigma."""
    table = Table(title=f"Morris screening: {summary.n_evaluations} evaluations -> {summary.out_dir}")
    for column in ("metric", "rank", "parameter", "mu*", "mu* conf", "mu", "sigma"):
        text = column in ("metric", "parameter")
        table.add_column(column, justify="left" if text else "right", overflow="fold" if text else "ellipsis")
    for metric, group in summary.indices.groupby("metric", sort=False):
        for k, (_, row) in enumerate(group.sort_values("rank").iterrows()):
            rank = "-" if np.isnan(row["rank"]) else f"{row['rank']:.0f}"      # '-': no usable trajectory
            table.add_row(metric if k == 0 else "", rank, row["parameter"],
                          *[f"{row[k]:.3g}" for k in ("mu_star", "mu_star_conf", "mu", "sigma")])
    return table
