"""Fit, rank and name the effect a model lacks.

1. Screening (:mod:`.screen`): every effect at every location, linear least squares on the
   inverse-dynamics residual; the best ``n_refine`` go on.
2. Refinement by re-simulation: the candidate's parameters (in units of their typical magnitude) by
   scipy's bounded ``least_squares`` on measured - simulated angles of the fitting trials.
3. Ranking: by the error on held-out trials (trials not used in the fit; without any, by BIC on the
   fitting trials, BIC = N ln(SSE/N) + k ln N). An effect is named only if it lowers the held-out mean
   squared error significantly: by more than MIN_GAIN of it and by more than Z_SIGNIFICANT times the
   spread that the sensor noise alone gives that gain (:func:`paired_z`; the noise's size and its
   correlation, white or not, are estimated from the residuals: :mod:`.noise`). The runner-up is "within the noise" when the same z
   against the winner is below Z_DISTINCT: the data cannot tell the two apart, and both are reported.
4. Greedy second step: the inverse-dynamics residual less the named effect's force is screened again,
   and another effect is added while held-out error still improves significantly (skipped when what
   is left of the mean squared error above the noise, mse - sigma^2, is below MIN_GAIN of it). Every
   step reports its runner-up and whether the data tell it from the step's choice; ``distinguishable``
   is true only when every step's choice is told from its runner-up.
5. Joint refit: with two or more effects named, all their parameters are refitted together (each was
   fitted with the ones before it fixed) and the joint fit is kept where it scores better; then each
   effect's functional form is chosen again with the others in the model (:func:`_reselect_forms`).
   Where the data are still unexplained, each named effect may be swapped for one screened with the
   others' forces removed (:func:`_swap_effects`).
6. Alternative path: where the greedy path leaves some channel's held-out error above
   EXPLAINED_FACTOR x the noise (the verdict would be ``partial``), its first choice may be a proxy for
   two effects: the path that starts from step 1's runner-up (ALTERNATIVE_PATHS of them, each
   significant on its own) is run to its end, and the path with the lower held-out error is kept.

Parameter uncertainty: the Gauss-Newton covariance s^2 (J^T J)^-1 at the optimum, inflated by N/N_eff
for the residuals' autocorrelation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.optimize import least_squares

from fingerexo_cli.batch.executors import JobPool
from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.effects import LIBRARY, EffectInstance, family_of, forms_of
from fingerexo_cli.workflows.diagnose.evaluate import FIT_STRIDE, Evaluator, residuals, residuals_and_rms
from fingerexo_cli.workflows.diagnose.noise import NoiseModel, gain_sd
from fingerexo_cli.workflows.diagnose.noise import estimate as estimate_noise
from fingerexo_cli.workflows.diagnose.noise import from_repeats as noise_from_repeats
from fingerexo_cli.workflows.diagnose.transmission import TRANSMISSION_EFFECTS
from fingerexo_cli.workflows.diagnose.screen import ScreenContext, ScreenResult, context_from_trials, screen

MIN_GAIN = 0.05
Z_SIGNIFICANT = 4.0
Z_DISTINCT = 2.0
MAX_EFFECTS = 2
FORM_CANDIDATES = 1          # the best refined candidates whose other functional forms are fitted too
JOINT_REFIT_NFEV = 15        # the joint refit of the named effects starts near its optimum
ALTERNATIVE_PATHS = 1        # step 1's runners-up tried as the first effect when the greedy path leaves a gap
SWAP_CANDIDATES = 2          # re-screened effects tried in place of each named one when the path leaves a gap
EXPLAINED_FACTOR = 1.5       # a channel is explained when its held-out gap is within this x the noise floor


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


def _outputs(trials: list[MeasuredTrial]) -> list[str]:
    return sorted(set.intersection(*(set(t.angle_rad) for t in trials)), key=list(trials[0].angle_rad).index)


def _effective_n(r: np.ndarray) -> float:
    """N (1 - rho) / (1 + rho), rho the lag-1 autocorrelation of ``r``: its count of independent samples."""
    x = r - r.mean()
    denom = float(x @ x)
    rho = min(max(float(x[1:] @ x[:-1]) / denom if denom > 0 else 0.0, 0.0), 0.99)
    return len(x) * (1 - rho) / (1 + rho)


def paired_z(r_a: np.ndarray, r_b: np.ndarray, noise: NoiseModel) -> float:
    """z that model b fits better than model a on held-out residuals r = measured - simulated: the gain
    mean(r_a^2 - r_b^2) over the spread that the sensor noise alone gives it, for noise that may be
    correlated (:func:`.noise.gain_sd`; white noise: 2 sigma rms(r_a - r_b) / sqrt(N))."""
    spread = gain_sd(noise, r_b, r_a - r_b)
    gain = float(np.mean(r_a**2 - r_b**2))
    if spread == 0:
        return 0.0 if gain == 0 else float(np.sign(gain) * np.inf)
    return gain / spread


def refine(model, exotendons, base: list[EffectInstance], start: EffectInstance, fit_trials, heldout_trials,
           outputs, max_nfev: int = 30, evaluator: Evaluator | None = None) -> Candidate:
    """Fit ``start``'s parameters (all of them, shape included) by re-simulation, ``base`` fixed."""
    candidate, _ = refine_jointly(model, exotendons, base, [start], fit_trials, heldout_trials, outputs, max_nfev,
                                  evaluator)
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
        cov = np.linalg.pinv(fit.jac.T @ fit.jac) * sse / max(n - k, 1) * n / _effective_n(r)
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


@dataclass(kw_only=True)
class Diagnosis:
    outputs: list[str]
    effects: list[EffectInstance]
    sd: list[dict[str, float]]
    nominal: Candidate
    final: Candidate
    candidates: list[dict]            # every candidate tried: name, location, step, score, held-out RMS
    runner_up: dict | None
    distinguishable: bool
    steps: list[dict]
    timing_s: dict[str, float]
    noise_sd_rad: float
    noise: dict = field(default_factory=dict)
    forms: list[dict] = field(default_factory=list)     # model selection between forms of a named effect


def _score(c: Candidate, use_heldout: bool) -> float:
    return c.heldout_mse if use_heldout else c.bic


def _tau_of(ctx: ScreenContext, inst: EffectInstance) -> np.ndarray:
    """The inverse-dynamics force of a fitted effect (:meth:`Effect.tau` at its parameters)."""
    effect = LIBRARY[inst.name]
    return effect.tau(ctx, inst.location, effect.defaults() | inst.parameters)


def diagnose(model: mujoco.MjModel, exotendons: list[str], fit_trials: list[MeasuredTrial],
             heldout_trials: list[MeasuredTrial] | None = None, n_refine: int = 4, workers: int | None = None,
             max_effects: int = MAX_EFFECTS, effects: list[str] | None = None, progress=None,
             base: list[EffectInstance] | None = None) -> Diagnosis:
    """Name what ``model`` (with the already-known ``base`` effects, e.g. an augmented model's listed
    ones) lacks to reproduce ``fit_trials``; judged on ``heldout_trials``. ``effects``: restrict the
    library to these names."""
    t_start = time.perf_counter()
    base = list(base or [])
    heldout_trials = heldout_trials or []
    use_heldout = bool(heldout_trials)
    outputs = _outputs(fit_trials + heldout_trials)
    ctx = context_from_trials(model, fit_trials, exotendons)
    for inst in base:
        ctx.residual = ctx.residual - _tau_of(ctx, inst)
    t_screen = time.perf_counter() - t_start

    nominal_r = residuals(model, exotendons, base, fit_trials, outputs, FIT_STRIDE)
    nominal_held, nominal_rms = (residuals_and_rms(model, exotendons, base, heldout_trials, outputs) if use_heldout
                                 else (None, {}))
    # where a load cell measures the finger-side tension, the transmission is not an angle effect
    load_cells = {e for e in exotendons if all(e in t.finger_tension_N for t in fit_trials + heldout_trials)}
    judged = heldout_trials if use_heldout else fit_trials
    noise = estimate_noise(nominal_held if use_heldout else residuals(model, exotendons, base, fit_trials, outputs),
                           len(judged[0].time_s), 1.0 / float(np.median(np.diff(judged[0].time_s))))
    repeated = noise_from_repeats(fit_trials + heldout_trials, outputs)
    if repeated is not None:          # trials that repeat one input: the noise's size from their differences
        noise = noise.with_repeats(*repeated)
    sigma = noise.sd
    nominal = Candidate([], {}, float(nominal_r @ nominal_r), len(nominal_r), 0, nominal_held, nominal_rms)
    setting = _Setting(model, exotendons, base, ctx, fit_trials, heldout_trials, outputs, use_heldout, noise,
                       load_cells, effects, n_refine, progress, t_start)
    residual_backup = ctx.residual
    pool = JobPool(workers, max_jobs=n_refine)
    finished = False
    try:
        ev = Evaluator(model, exotendons, fit_trials, heldout_trials, outputs, pool)
        if _at_noise_floor(nominal, use_heldout, sigma):    # nothing above the noise to explain: no effect can gain
            path = _Path([], [], nominal, [{"step": 1, "best": None, "significant": False, "reason":
                          "the nominal model is at the sensor-noise floor: no effect can gain MIN_GAIN"}], [], [])
        else:
            path = _greedy(ev, setting, nominal, max_effects)
            # a greedy path that leaves the data unexplained may have taken a proxy first: the path
            # through step 1's runner-up is tried, and the one with the lower held-out error kept
            alternatives = [c for c in path.first_refined[1:1 + ALTERNATIVE_PATHS]
                            if _significant(nominal, c, use_heldout, noise)]
            if max_effects > 1 and not _explained(path.current, sigma, use_heldout) and alternatives:
                tried = [{"first": path.chosen[0].as_dict() if path.chosen else None, "score": _score(path.current, use_heldout)}]
                for alternative in alternatives:
                    ctx.residual = residual_backup
                    other = _greedy(ev, setting, nominal, max_effects, first=alternative)
                    tried.append({"first": alternative.new.as_dict(), "score": _score(other.current, use_heldout)})
                    if _score(other.current, use_heldout) < _score(path.current, use_heldout):
                        path = other
                setting.record(path, {"step": "alternative paths", "tried": tried,
                                   "kept": path.chosen[0].as_dict() if path.chosen else None})
        finished = True
    finally:
        ctx.residual = residual_backup
        pool.close() if finished else pool.kill()
    chosen = path.chosen
    return Diagnosis(outputs=outputs, effects=chosen, sd=path.chosen_sd, nominal=nominal, final=path.current,
                     candidates=path.table, runner_up=path.runner_up, distinguishable=path.distinguishable,
                     steps=path.steps, timing_s={"screen": t_screen, "total": time.perf_counter() - t_start},
                     noise_sd_rad=sigma, noise=noise.as_dict(),
                     forms=[f for f in path.forms
                            if any(f["location"] == e.location and f["chosen"] == e.name for e in chosen)])


@dataclass
class _Setting:
    """What every step of a diagnosis shares."""
    model: mujoco.MjModel
    exotendons: list[str]
    base: list[EffectInstance]
    ctx: ScreenContext
    fit_trials: list[MeasuredTrial]
    heldout_trials: list[MeasuredTrial]
    outputs: list[str]
    use_heldout: bool
    noise: NoiseModel
    load_cells: set[str]
    effects: list[str] | None
    n_refine: int
    progress: object = None
    t_start: float = field(default_factory=time.perf_counter)

    def record(self, path: "_Path", step: dict) -> None:
        """Append a step's record, with the seconds since the diagnosis began."""
        path.steps.append(step | {"elapsed_s": time.perf_counter() - self.t_start})


@dataclass
class _Path:
    """One sequence of named effects: the effects, their SDs, the best candidate (all of them fitted),
    the steps' records, the candidates table, the form selections and step 1's refined candidates."""
    chosen: list[EffectInstance]
    chosen_sd: list[dict[str, float]]
    current: Candidate
    steps: list[dict]
    table: list[dict]
    forms: list[dict]
    runner_up: dict | None = None
    distinguishable: bool = True
    first_refined: list[Candidate] = field(default_factory=list)


def _greedy(ev: Evaluator, st: _Setting, nominal: Candidate, max_effects: int, first: Candidate | None = None) -> _Path:
    """Steps 1.. of the module docstring from the nominal model: screen, refine, choose the form, add the
    best effect while it is significant; then the joint refit. ``first``: step 1's effect is given (an
    alternative path), its form chosen as in any step."""
    ctx, use_heldout, noise = st.ctx, st.use_heldout, st.noise
    start_residual = ctx.residual
    path = _Path([], [], nominal, [], [], [])
    for step in range(max_effects):
        if step == 0 and first is not None:
            refined, top = [first], []
        else:
            screened = _screened(st, path.chosen)
            top = _distinct_top(screened, st.n_refine)
            jobs = [(st.model, st.exotendons, st.base + path.chosen, s.instance(), st.fit_trials, st.heldout_trials,
                     st.outputs) for s in top]
            refined = ev.map(refine, jobs)
            if st.progress:
                st.progress(step, len(refined))
            for s, c in zip(top, refined):
                path.table.append({"name": c.new.name, "location": c.new.location, "step": step + 1,
                                   "screen_reduction": s.reduction, "score": _score(c, use_heldout), "bic": c.bic,
                                   "heldout_rms": float(np.sqrt(c.heldout_mse)) if use_heldout else None,
                                   "parameters": c.new.parameters})
            for s in screened[len(top):]:
                path.table.append({"name": s.name, "location": s.location, "step": step + 1,
                                   "screen_reduction": s.reduction, "score": None, "bic": None, "heldout_rms": None,
                                   "parameters": s.parameters})
        refined.sort(key=lambda c: _score(c, use_heldout))
        for k in range(min(FORM_CANDIDATES, len(refined))):     # the best FORM_CANDIDATES, each in its best form
            chosen_form, selection = _select_form(ev, st.model, st.exotendons, st.base + path.chosen, refined[k],
                                                  st.fit_trials, st.heldout_trials, st.outputs, use_heldout, noise)
            if selection:
                path.forms.append(selection)
                refined[k] = chosen_form
        refined.sort(key=lambda c: _score(c, use_heldout))
        if step == 0:
            path.first_refined = list(refined)
        best = refined[0]
        significant = _significant(path.current, best, use_heldout, noise)
        st.record(path, {"step": step + 1, "best": best.new.as_dict(), "significant": significant,
                           "score_before": _score(path.current, use_heldout), "score_after": _score(best, use_heldout)}
                          | ({"given": True} if step == 0 and first is not None else {}))
        if not significant:
            break
        if len(refined) > 1:
            second = refined[1]
            z = (paired_z(second.heldout_r, best.heldout_r, noise) if use_heldout
                 else (second.bic - best.bic) / 2.0)
            step_runner_up = {"name": second.new.name, "location": second.new.location,
                              "parameters": second.new.parameters, "score": _score(second, use_heldout),
                              "heldout_rms": float(np.sqrt(second.heldout_mse)) if use_heldout else None,
                              "z_behind": float(z)}
            path.steps[-1] |= {"runner_up": step_runner_up, "distinguishable": bool(z >= Z_DISTINCT)}
            if step == 0:
                path.runner_up = step_runner_up
            path.distinguishable = path.distinguishable and bool(z >= Z_DISTINCT)
        path.chosen.append(_simplest(best.new, best.sd))
        path.chosen_sd.append(best.sd)
        path.current = best
        ctx.residual = ctx.residual - _tau_of(ctx, best.new)
        if _at_noise_floor(path.current, use_heldout, noise.sd):
            st.record(path, {"step": step + 2, "best": None, "significant": False,
                               "reason": "the remaining gap is at the sensor-noise floor: no effect can gain MIN_GAIN"})
            break
    if len(path.chosen) > 1:
        path.current, path.chosen, path.chosen_sd, joint = _refit_jointly(
            st.model, st.exotendons, st.base, path.chosen, path.chosen_sd, path.current, st.fit_trials,
            st.heldout_trials, st.outputs, use_heldout, ev)
        st.record(path, joint)
        _reselect_forms(ev, st, path)
        if not _explained(path.current, noise.sd, use_heldout) and _swap_effects(ev, st, path, start_residual):
            _reselect_forms(ev, st, path)
    return path


def _screened(st: _Setting, named_effects: list[EffectInstance]) -> list[ScreenResult]:
    """The screening of ``st.ctx.residual``, less the effects already named (any form of their family at
    their location) and the transmission effects of exotendons whose finger-side tension is measured."""
    taken = {(family_of(e.name), e.location) for e in named_effects}
    return [s for s in screen(st.ctx, st.effects) if (family_of(s.name), s.location) not in taken
            and not (s.name in TRANSMISSION_EFFECTS and s.location in st.load_cells)]


def _swap_effects(ev: Evaluator, st: _Setting, path: _Path, start_residual: np.ndarray) -> bool:
    """Stepwise selection's swap, for a path that leaves the data unexplained: an effect named early, while
    the others were missing, may be a proxy (a wide passive-stiffness curve for a joint offset beside a
    strap's compliance). For each named effect, the inverse-dynamics residual less the *other* named
    effects' forces is screened again; the best SWAP_CANDIDATES effects not yet named are each fitted
    together with the others (:func:`refine_jointly`, from their current values) and the best replaces it
    where it scores better. True where an effect was replaced."""
    ctx, use_heldout = st.ctx, st.use_heldout
    swapped = False
    try:
        for i in range(len(path.chosen)):
            if _explained(path.current, st.noise.sd, use_heldout):
                break
            others = [e for j, e in enumerate(path.chosen) if j != i]
            ctx.residual = start_residual - sum(_tau_of(ctx, e) for e in others)
            top = _screened(st, path.chosen)[:SWAP_CANDIDATES]
            fits = ev.map(refine_jointly, [(st.model, st.exotendons, st.base, others + [s.instance()],
                                            st.fit_trials, st.heldout_trials, st.outputs, JOINT_REFIT_NFEV)
                                           for s in top])
            if not fits:
                continue
            fits.sort(key=lambda f: _score(f[0], use_heldout))
            best, sds = fits[0]
            kept = _score(best, use_heldout) < _score(path.current, use_heldout)
            record = {"step": "swap", "replaced": path.chosen[i].as_dict(), "kept": bool(kept),
                      "tried": [{"effect": f.new.as_dict(), "score": _score(f, use_heldout)} for f, _ in fits],
                      "score_before": _score(path.current, use_heldout), "score_after": _score(best, use_heldout)}
            if kept:        # its runner-up: the effect it replaces or the other one tried, whichever scores better
                rival = min([path.current] + [f for f, _ in fits[1:]], key=lambda c: _score(c, use_heldout))
                z = (paired_z(rival.heldout_r, best.heldout_r, st.noise) if use_heldout
                     else (rival.bic - best.bic) / 2.0)
                record |= {"runner_up": {"name": rival.new.name if rival is not path.current else path.chosen[i].name,
                                         "location": rival.new.location if rival is not path.current
                                         else path.chosen[i].location, "z_behind": float(z)},
                           "distinguishable": bool(z >= Z_DISTINCT)}
                path.distinguishable = path.distinguishable and bool(z >= Z_DISTINCT)
            st.record(path, record)
            if kept:
                fitted = best.effects[len(st.base):]
                order = [j for j in range(len(path.chosen)) if j != i] + [i]
                for j, inst, sd in zip(order, fitted, sds):
                    path.chosen[j] = _simplest(inst, sd)
                    path.chosen_sd[j] = sd
                path.current = best
                swapped = True
    finally:
        ctx.residual = start_residual - sum(_tau_of(ctx, e) for e in path.chosen)
    return swapped


def _reselect_forms(ev: Evaluator, st: _Setting, path: _Path) -> None:
    """Each named effect's form was chosen in its own step, while the effects named after it were still
    missing from the model (a linear tendon friction beside an unexplained compliance can score better as
    a capstan): with every effect named, each one's form is chosen again, the others fixed at their
    (jointly refitted) values, every form (the named one too) refitted on that base; the chosen form's fit
    replaces the effect where it scores better than the path's."""
    for i, inst in enumerate(list(path.chosen)):
        if len(forms_of(inst.name)) < 2:
            continue
        others = [e for j, e in enumerate(path.chosen) if j != i]
        current = path.current
        as_last = Candidate(st.base + others + [inst], path.chosen_sd[i], current.sse_fit, current.n_fit,
                            current.n_params, current.heldout_r, current.heldout_rms, current.nfev)
        chosen_form, selection = _select_form(ev, st.model, st.exotendons, st.base + others, as_last,
                                              st.fit_trials, st.heldout_trials, st.outputs, st.use_heldout, st.noise,
                                              refit_best=True)
        if selection is None:
            continue
        path.forms = [f for f in path.forms if f["location"] != inst.location] + [selection | {"reselected": True}]
        changed = chosen_form.new.name != inst.name
        st.record(path, {"step": "form reselection", "location": inst.location, "was": inst.name,
                           "chosen": chosen_form.new.name, "changed": bool(changed)})
        if _score(chosen_form, st.use_heldout) < _score(current, st.use_heldout):
            path.chosen[i] = _simplest(chosen_form.new, chosen_form.sd)
            path.chosen_sd[i] = chosen_form.sd
            path.current = chosen_form


def _explained(c: Candidate, sigma: float, use_heldout: bool) -> bool:
    """Every channel's held-out RMS within EXPLAINED_FACTOR x the noise SD (the report's ``explained``)."""
    if not use_heldout or not c.heldout_rms:
        return True
    return max(c.heldout_rms.values()) <= EXPLAINED_FACTOR * sigma


def _refit_jointly(model, exotendons, base, chosen, chosen_sd, current: Candidate, fit_trials, heldout_trials,
                   outputs, use_heldout: bool, evaluator: Evaluator | None = None):
    """The named effects were fitted one after another, each with the ones before it fixed: refit all of
    their parameters together, started from those values, and keep the joint fit where it scores better
    (held-out error; BIC without held-out trials; the same parameters, so no penalty)."""
    joint, sds = refine_jointly(model, exotendons, base, chosen, fit_trials, heldout_trials, outputs,
                                max_nfev=JOINT_REFIT_NFEV, evaluator=evaluator)
    kept = _score(joint, use_heldout) < _score(current, use_heldout)
    record = {"step": "joint refit", "effects": [e.as_dict() for e in joint.effects[len(base):]], "kept": bool(kept),
              "score_before": _score(current, use_heldout), "score_after": _score(joint, use_heldout)}
    if not kept:
        return current, chosen, chosen_sd, record
    refitted = [_simplest(e, sd) for e, sd in zip(joint.effects[len(base):], sds)]
    return joint, refitted, sds, record


BASE_TOLERANCE = 0.01     # of a parameter's range: a nested form this close to its base value is the base form


def _simplest(inst: EffectInstance, sd: dict[str, float]) -> EffectInstance:
    """The simplest form the fit cannot tell from the one fitted: a power-law damping exponent within 2 SD
    of 1 is viscous (MJCF damping); a nested form whose extra parameters sit at their base values (within
    2 SD, or BASE_TOLERANCE of their range: a Stribeck ratio of 1.0002) is its family's screened form, with
    the parameters they share (Coulomb friction at the Stribeck form's Coulomb level)."""
    n = inst.parameters.get("exponent")
    if inst.name == "joint_damping" and n is not None and abs(n - 1.0) <= 2.0 * sd.get("exponent", 0.0):
        return EffectInstance(inst.name, inst.location, inst.parameters | {"exponent": 1.0})
    effect = LIBRARY[inst.name]
    base = effect.base_values()
    if base and family_of(inst.name) != inst.name:
        ranges = {p.name: p.hi - p.lo for p in effect.params}
        at_base = all(abs(inst.parameters.get(k, v) - v) <= max(2.0 * sd.get(k, 0.0), BASE_TOLERANCE * ranges[k])
                      for k, v in base.items())
        if at_base:
            family = family_of(inst.name)
            shared = {p.name for p in LIBRARY[family].params}
            return EffectInstance(family, inst.location, {k: v for k, v in inst.parameters.items() if k in shared})
    return inst


def _select_form(ev: Evaluator, model, exotendons, base, best: Candidate, fit_trials, heldout_trials, outputs,
                 use_heldout: bool, noise: NoiseModel, refit_best: bool = False) -> tuple[Candidate, dict | None]:
    """Model selection between the functional forms of the best candidate's effect (tendon friction:
    linear or capstan): every other form is fitted at the same location (started from the best's
    parameter where the forms have one each, else from the shared parameters and the point where the
    form is its family's screened one; such a form is also fitted from its typical values, and the better
    of the two fits kept), and, from the form with the fewest parameters up, a form with more parameters
    is kept only where it lowers the held-out error significantly (:func:`_form_significant`), one with
    as many where it scores better. ``distinguishable`` is false where the runner-up form is within
    Z_DISTINCT noise SDs. The evidence: each form's score and held-out RMS, and how many noise SDs the
    runner-up is behind (``z_behind``; < 0: the kept, simpler form is that far behind the best-scoring one).
    ``refit_best``: ``best``'s own form is refitted beside the others (its parameters were fitted with a
    different base), so that every form is fitted on the same base."""
    forms = [f for f in forms_of(best.new.name) if f != best.new.name]
    if not forms:
        return best, None
    value = list(best.new.parameters.values())
    starts = [best.new] if refit_best else []
    for form in forms:
        if LIBRARY[form].nested_start:        # a second start at the form's typical values (the fits may stall)
            starts.append(EffectInstance(form, best.new.location, {}))
        params = LIBRARY[form].params
        if len(params) == 1 == len(value):          # one parameter each (mu and mu x wrap angle)
            start = {params[0].name: value[0]}
        else:                                       # the shared parameters, the others where the forms meet
            start = {q.name: best.new.parameters[q.name] for q in params if q.name in best.new.parameters}
            start |= LIBRARY[form].nested_start
        start = {q.name: min(max(start[q.name], q.lo), q.hi) for q in params if q.name in start}
        starts.append(EffectInstance(form, best.new.location, start))
    others = ev.map(refine, [(model, exotendons, base, s, fit_trials, heldout_trials, outputs) for s in starts])
    if refit_best:
        refit, *others = others
        best = min(best, refit, key=lambda c: _score(c, use_heldout))
    fits = {}
    for c in sorted(others, key=lambda c: _score(c, use_heldout)):    # each form's best start
        fits.setdefault(c.new.name, c)
    ranked = sorted([best, *fits.values()], key=lambda c: _score(c, use_heldout))

    def behind(c: Candidate, lead: Candidate) -> float:
        return paired_z(c.heldout_r, lead.heldout_r, noise) if use_heldout else (c.bic - lead.bic) / 2.0

    def n_params(c: Candidate) -> int:
        return len(LIBRARY[c.new.name].params)

    # from the simplest form up: a form with more parameters must beat the kept one as an effect must
    # beat the model without it (_significant), one with as many must score better
    winner, *richer = sorted(ranked, key=lambda c: (n_params(c), _score(c, use_heldout)))
    for c in richer:
        if (_form_significant(winner, c, use_heldout, noise) if n_params(c) > n_params(winner)
                else _score(c, use_heldout) < _score(winner, use_heldout)):
            winner = c
    second = next(c for c in ranked if c is not winner)
    z = behind(second, winner) if winner is ranked[0] else -behind(winner, ranked[0])
    evidence = [{"form": c.new.name, "parameters": c.new.parameters, "score": _score(c, use_heldout), "bic": c.bic,
                 "heldout_rms": float(np.sqrt(c.heldout_mse)) if use_heldout else None} for c in ranked]
    return winner, {"family": family_of(best.new.name), "location": best.new.location, "chosen": winner.new.name,
                    "forms": evidence, "z_behind": float(z), "distinguishable": bool(z >= Z_DISTINCT),
                    "judged_on": "held-out error" if use_heldout else "BIC"}


def _form_significant(simple: Candidate, rich: Candidate, use_heldout: bool, noise: NoiseModel) -> bool:
    """A form with more parameters earns them: its held-out gain over the simpler form is more than
    Z_SIGNIFICANT noise SDs and more than MIN_GAIN of what the simpler form leaves above the noise floor
    (mse - sigma^2; an effect's own test compares with the whole mse, which at 1 deg of noise is mostly
    noise). Without held-out trials: BIC, as for an effect."""
    if not use_heldout:
        return _significant(simple, rich, use_heldout, noise)
    gain = simple.heldout_mse - rich.heldout_mse
    excess = max(simple.heldout_mse - noise.sd**2, 0.0)
    return bool(gain > MIN_GAIN * excess and paired_z(simple.heldout_r, rich.heldout_r, noise) > Z_SIGNIFICANT)


def _distinct_top(screened: list[ScreenResult], n: int) -> list[ScreenResult]:
    return screened[:n]


def _at_noise_floor(c: Candidate, use_heldout: bool, sigma: float) -> bool:
    """No further effect can lower the mean squared error by MIN_GAIN: at most mse - sigma^2 is left."""
    mse = c.heldout_mse if use_heldout else c.sse_fit / c.n_fit
    return bool(mse - sigma**2 < MIN_GAIN * mse)


def _significant(before: Candidate, after: Candidate, use_heldout: bool, noise: NoiseModel) -> bool:
    if use_heldout:
        gain = 1.0 - after.heldout_mse / before.heldout_mse
        return bool(gain > MIN_GAIN and paired_z(before.heldout_r, after.heldout_r, noise) > Z_SIGNIFICANT)
    return bool(before.bic - after.bic > 10.0 * np.log(before.n_fit))
