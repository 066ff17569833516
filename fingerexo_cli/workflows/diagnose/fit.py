"""The fit stage of a diagnosis: a candidate effect's parameters by re-simulation (:func:`refine`), or
several effects' together (:func:`refine_jointly`), scored on the held-out trials (without any, by BIC on
the fitting trials, BIC = N ln(SSE/N) + k ln N).

Refinement: the candidate's parameters (in units of their typical magnitude) by scipy's bounded
``least_squares`` on measured - simulated angles of the fitting trials, from the screening's estimate
or, for an effect of one parameter, from the best of that estimate and SCAN_POINTS values across the
parameter's range (:func:`scan_start`). Parameter uncertainty: the
Gauss-Newton covariance s^2 (J^T J)^-1 at the optimum, inflated by N/N_eff for the residuals'
autocorrelation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from fingerexo_cli.model.effects import LIBRARY, EffectInstance
from fingerexo_cli.workflows.diagnose.evaluate import Evaluator

JOINT_REFIT_NFEV = 15        # the joint refit of the named effects starts near its optimum
SCAN_POINTS = 6              # a one-parameter effect's starts across its range, beside the screening's


@dataclass
class Candidate:
    effects: list[EffectInstance]          # the base effects and, last, this candidate's (fitted)
    sd: dict[str, float]
    sse_fit: float
    n_fit: int
    n_params: int
    heldout_r: np.ndarray | None           # held-out residual per sample (all channels)
    heldout_rms: dict[str, float] = field(default_factory=dict)
    nfev: int = 0

    @property
    def new(self) -> EffectInstance:
        return self.effects[-1]

    @property
    def bic(self) -> float:
        n = self.n_fit
        return float(n * np.log(max(self.sse_fit, 1e-300) / n) + self.n_params * np.log(n))

    @property
    def heldout_mse(self) -> float:
        return float(np.mean(self.heldout_r**2)) if self.heldout_r is not None else float("nan")


def effective_n(r: np.ndarray) -> float:
    """N (1 - rho) / (1 + rho), rho the lag-1 autocorrelation of ``r``: its count of independent samples."""
    x = r - r.mean()
    denom = float(x @ x)
    rho = min(max(float(x[1:] @ x[:-1]) / denom if denom > 0 else 0.0, 0.0), 0.99)
    return len(x) * (1 - rho) / (1 + rho)


def scan_start(ev: Evaluator, base: list[EffectInstance], start: EffectInstance) -> EffectInstance:
    """The start of a one-parameter effect's fit: of the screening's value and SCAN_POINTS values spread
    evenly inside the parameter's range (lo + (i + 1/2) (hi - lo) / SCAN_POINTS), the one whose fitting
    residual is smallest (the screening's value where it ties). The re-simulated residual need not be
    convex in the parameter: an open-loop replay of a finger that constant tensions do not hold still
    lands on another posture island when the parameter is far off (a tendon friction of 0.1 instead of
    0.3 leaves a fitting trial ~28 deg off, flat from 0 to 0.1), where a local fit from the screening's
    linearised estimate stays. Effects of several parameters start from the screening's values."""
    params = LIBRARY[start.name].params
    if len(params) != 1:
        return start
    q = params[0]
    values = [start.parameters.get(q.name, q.typical)] + [q.lo + (i + 0.5) * (q.hi - q.lo) / SCAN_POINTS
                                                           for i in range(SCAN_POINTS)]
    starts = [EffectInstance(start.name, start.location, start.parameters | {q.name: float(v)}) for v in values]
    sse = [float(r @ r) for r in ev.fit([base + [s] for s in starts])]
    return starts[int(np.argmin(sse))]


def refine(model, exotendons, base: list[EffectInstance], start: EffectInstance, fit_trials, heldout_trials,
           outputs, max_nfev: int = 30, evaluator: Evaluator | None = None) -> Candidate:
    """Fit ``start``'s parameters (all of them, shape included) by re-simulation, ``base`` fixed, from
    :func:`scan_start`'s value for an effect of one parameter."""
    ev = evaluator or Evaluator(model, exotendons, fit_trials, heldout_trials or [], outputs)
    candidate, _ = refine_jointly(model, exotendons, base, [scan_start(ev, base, start)], fit_trials, heldout_trials,
                                  outputs, max_nfev, ev)
    return candidate


def refine_jointly(model, exotendons, base: list[EffectInstance], starts: list[EffectInstance], fit_trials,
                   heldout_trials, outputs, max_nfev: int = 30,
                   evaluator: Evaluator | None = None) -> tuple[Candidate, list[dict[str, float]]]:
    """Fit every parameter of ``starts`` together (in units of their typical magnitudes, bounded) by
    re-simulation, ``base`` fixed: the candidate (its ``sd`` the last effect's) and each effect's SDs.
    ``evaluator``: where the residuals are computed (:mod:`.evaluate`; by default here, one by one)."""
    ev = evaluator or Evaluator(model, exotendons, fit_trials, heldout_trials or [], outputs)
    specs = [(i, q) for i, s in enumerate(starts) for q in LIBRARY[s.name].params]
    typical = np.array([q.typical for _, q in specs])
    lo = np.array([q.lo for _, q in specs]) / typical
    hi = np.array([q.hi for _, q in specs]) / typical
    x0 = np.clip(np.array([starts[i].parameters.get(q.name, q.typical) for i, q in specs]) / typical,
                 lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))

    def instances(z):
        values = [{} for _ in starts]
        for (i, q), v in zip(specs, z * typical):
            values[i][q.name] = float(v)
        return [EffectInstance(s.name, s.location, v) for s, v in zip(starts, values)]

    def fun(z):
        return ev.fit([base + instances(z)])[0]

    def jacobian_columns(_fun, zs):       # a finite-difference Jacobian's evaluations, side by side
        return ev.fit([base + instances(z) for z in zs])

    fit = least_squares(fun, x0, bounds=(lo, hi), diff_step=1e-2, max_nfev=max_nfev, x_scale=1.0,
                        workers=jacobian_columns if ev.pooled else None)
    r = fit.fun
    n, k = len(r), len(specs)
    sse = float(r @ r)
    try:
        cov = np.linalg.pinv(fit.jac.T @ fit.jac) * sse / max(n - k, 1) * n / effective_n(r)
        sd_all = np.sqrt(np.maximum(np.diag(cov), 0.0)) * typical
    except np.linalg.LinAlgError:
        sd_all = np.full(k, np.nan)
    sds = [{} for _ in starts]
    for (i, q), v in zip(specs, sd_all):
        sds[i][q.name] = float(v)
    fitted = base + instances(fit.x)
    held_r, held_rms = None, {}
    if heldout_trials:
        held_r, held_rms = ev.heldout(fitted)
    n_base = sum(len(LIBRARY[b.name].params) for b in base)
    return Candidate(fitted, sds[-1], sse, n, n_base + k, held_r, held_rms, int(fit.nfev)), sds


def score(c: Candidate, use_heldout: bool) -> float:
    return c.heldout_mse if use_heldout else c.bic
