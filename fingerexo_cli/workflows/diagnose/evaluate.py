"""Re-simulation residuals of a diagnosis' trials, computed here or in a process pool's workers.

A fit (scipy's ``least_squares``) asks for one residual vector per iteration and for one per parameter
in each finite-difference Jacobian. With a pool (:class:`Evaluator`), the fits of a step run side by
side in threads of this process and every residual vector is one job for the pool's workers: the
workers stay busy while any fit has an evaluation waiting, whatever the fits' sizes, and a fit's
Jacobian columns run side by side (``least_squares(workers=...)``). A replay is deterministic, so a fit
gives the same numbers wherever its evaluations ran.
"""

from __future__ import annotations

import pickle
import uuid
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import numpy as np

from fingerexo_cli.batch.executors import JobPool
from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.effects import EffectInstance, make_plan
from fingerexo_cli.workflows.diagnose.replay import replay_measured

FIT_STRIDE = 4               # every 4th sample of a 100 Hz trial enters the fit
FIT_SEGMENT_S = 0.5          # the fit's replay restarts from the measured state this often (multiple shooting)


def residuals(model, exotendons, effects, trials, outputs, stride=1, segment_s=None) -> np.ndarray:
    """measured - simulated for every trial, channel and (strided) sample, concatenated; ``segment_s``:
    the replay restarted from the measured state this often (:func:`.replay.replay_measured`)."""
    return _replayed(model, exotendons, effects, trials, outputs, stride, segment_s)[0]


def fitting_residuals(model, exotendons, effects, trials, outputs) -> np.ndarray:
    """The residuals a fit minimises: every FIT_STRIDE-th sample of replays restarted from the measured
    state every FIT_SEGMENT_S (multiple shooting: smooth in the parameters where one replay of a whole
    trial is not); held-out trials and verdicts are judged on whole replays."""
    return residuals(model, exotendons, effects, trials, outputs, FIT_STRIDE, FIT_SEGMENT_S)


def residuals_and_rms(model, exotendons, effects, trials, outputs) -> tuple[np.ndarray, dict[str, float]]:
    """:func:`residuals` of every sample and each channel's RMS over the trials, from one replay each."""
    return _replayed(model, exotendons, effects, trials, outputs, 1)


def _replayed(model, exotendons, effects, trials, outputs, stride, segment_s=None) -> tuple[np.ndarray, dict[str, float]]:
    plan = make_plan(model, exotendons, effects)
    parts, squares = [], {j: [] for j in outputs}
    for trial in trials:
        sim = replay_measured(plan, trial, exotendons, outputs, segment_s)
        for j in outputs:
            diff = trial.angle_rad[j] - sim.angle_rad[j]
            parts.append(diff[::stride])
            squares[j].append(diff**2)
    r = np.concatenate(parts)
    rms = {j: float(np.sqrt(np.mean(np.concatenate(v)))) for j, v in squares.items()}
    return np.where(np.isfinite(r), r, 1.0), rms     # a diverged simulation counts as 1 rad everywhere


_worker_key: str | None = None
_worker_context: tuple | None = None


def _evaluate_job(job: tuple) -> np.ndarray | tuple[np.ndarray, dict[str, float]]:
    """A pool worker's evaluation: the context (model, trials) is unpickled once per diagnosis."""
    global _worker_key, _worker_context
    key, blob, effects, heldout = job
    if key != _worker_key:
        _worker_context, _worker_key = pickle.loads(blob), key
    return _evaluate(_worker_context, effects, heldout)


def _evaluate(context: tuple, effects: list[EffectInstance], heldout: bool):
    model, exotendons, fit_trials, heldout_trials, outputs = context
    if heldout:
        return residuals_and_rms(model, exotendons, effects, heldout_trials, outputs)
    return fitting_residuals(model, exotendons, effects, fit_trials, outputs)


class Evaluator:
    """The fitting residuals (every FIT_STRIDE-th sample) and held-out residuals of one diagnosis' trials
    for given effects; ``pool``: each evaluation a job for its workers (none, or one worker: here)."""

    def __init__(self, model, exotendons: list[str], fit_trials: list[MeasuredTrial],
                 heldout_trials: list[MeasuredTrial], outputs: list[str], pool: JobPool | None = None):
        self._context = (model, list(exotendons), list(fit_trials), list(heldout_trials), list(outputs))
        self._pool = pool if pool is not None and pool.workers > 1 else None
        self._key = uuid.uuid4().hex
        self._blob = pickle.dumps(self._context) if self._pool else b""

    @property
    def pooled(self) -> bool:
        return self._pool is not None

    def _run(self, effect_sets: list[list[EffectInstance]], heldout: bool) -> list:
        if not self._pool:
            return [_evaluate(self._context, effects, heldout) for effects in effect_sets]
        return self._pool.map(_evaluate_job, [(self._key, self._blob, effects, heldout) for effects in effect_sets])

    def fit(self, effect_sets: list[list[EffectInstance]]) -> list[np.ndarray]:
        """The fitting residuals for each set of effects."""
        return self._run(effect_sets, heldout=False)

    def heldout(self, effects: list[EffectInstance]) -> tuple[np.ndarray, dict[str, float]]:
        """The held-out residuals of every sample and each channel's RMS."""
        return self._run([effects], heldout=True)[0]

    def map(self, fn: Callable, jobs: list[tuple]) -> list:
        """``fn(*job, evaluator=self)`` for every job, in threads when the evaluations go to a pool (each
        thread mostly waits for its jobs); results in job order."""
        if not self._pool or len(jobs) < 2:
            return [fn(*job, evaluator=self) for job in jobs]
        threads = ThreadPoolExecutor(max_workers=len(jobs))
        try:
            futures = [threads.submit(fn, *job, evaluator=self) for job in jobs]
            return [f.result() for f in futures]
        finally:
            threads.shutdown(wait=False, cancel_futures=True)
