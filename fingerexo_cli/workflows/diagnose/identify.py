"""The search of a diagnosis: which effects, in which forms, name what the model lacks. The pipeline's
stages, each a module passing values (``fingerexo diagnose``, :mod:`.run`): locate (:mod:`.where`),
screen (:mod:`.screen`), fit (:mod:`.fit`), select (:mod:`.selection`), here the search that strings the
three together, then augment (:mod:`fingerexo_cli.model.augment`) and verify (:mod:`.verify`).

1. Screening: every effect at every location, linear least squares on the inverse-dynamics residual;
   the best ``n_refine`` go on.
2. Refinement by re-simulation (:func:`.fit.refine`).
3. Ranking and naming (:mod:`.selection`): by the error on held-out trials (without any, by BIC); an
   effect is named only if it lowers the held-out error significantly, in the form the data choose.
   Where the held-out trials show no gap above the noise floor but the fitting trials do
   (:func:`.selection.heldout_unexercised`: their inputs do not exercise what the fitting trials show),
   the diagnosis is judged on the fitting trials, by BIC, as without held-out trials.
4. Greedy second step: the inverse-dynamics residual less the named effect's force is screened again,
   and another effect is added while held-out error still improves significantly (skipped when what
   is left of the mean squared error above the noise, mse - sigma^2, is below MIN_GAIN of it). Every
   step reports its runner-up and whether the data tell it from the step's choice; ``distinguishable``
   is true only when every step's choice is told from its runner-up.
5. Joint refit: with two or more effects named, all their parameters are refitted together (each was
   fitted with the ones before it fixed) and the joint fit is kept where it scores better; then each
   effect's functional form is chosen again with the others in the model (:func:`reselect_forms`).
   Where the data are still unexplained, each named effect may be swapped for one screened with the
   others' forces removed (:func:`swap_effects`).
6. Alternative path: where the greedy path leaves some channel's held-out error above
   EXPLAINED_FACTOR x the noise (the verdict would be ``partial``), its first choice may be a proxy for
   two effects: the path that starts from step 1's runner-up (ALTERNATIVE_PATHS of them, each
   significant on its own) is run to its end, and the path with the lower held-out error is kept.

The screening residual is a value each path carries (what its named effects leave of the residual the
known effects leave), never a field of the screening context changed in place.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from fingerexo_cli.batch.executors import JobPool
from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.effects import LIBRARY, EffectInstance, family_of, forms_of
from fingerexo_cli.workflows.diagnose.evaluate import (
    FIT_STRIDE, Evaluator, fitting_residuals, residuals, residuals_and_rms)
from fingerexo_cli.workflows.diagnose.fit import JOINT_REFIT_NFEV, Candidate, refine, refine_jointly, score
from fingerexo_cli.workflows.diagnose.noise import NoiseModel
from fingerexo_cli.workflows.diagnose.noise import estimate as estimate_noise
from fingerexo_cli.workflows.diagnose.noise import from_repeats as noise_from_repeats
from fingerexo_cli.workflows.diagnose.screen import ScreenContext, ScreenResult, context_from_trials, screen
from fingerexo_cli.workflows.diagnose.selection import (
    EXPLAINED_FACTOR, Z_DISTINCT, at_noise_floor, explained, heldout_unexercised, paired_z, select_form, significant,
    simplest)
from fingerexo_cli.workflows.diagnose.transmission import TRANSMISSION_EFFECTS
from fingerexo_cli.workflows.diagnose.where import shared_outputs

MAX_EFFECTS = 2
FORM_CANDIDATES = 1          # the best refined candidates whose other functional forms are fitted too
ALTERNATIVE_PATHS = 1        # step 1's runners-up tried as the first effect when the greedy path leaves a gap
SWAP_CANDIDATES = 2          # re-screened effects tried in place of each named one when the path leaves a gap

__all__ = ["ALTERNATIVE_PATHS", "EXPLAINED_FACTOR", "FIT_STRIDE", "MAX_EFFECTS", "Candidate", "Diagnosis", "Evaluator",
           "Path", "Setting", "diagnose", "refine", "refine_jointly", "reselect_forms", "residuals", "residuals_and_rms",
           "swap_effects"]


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
    heldout_unexercised: bool = False   # judged on the fitting trials: the held-out ones show no gap they do
    judged_rms_before: dict[str, float] = field(default_factory=dict)   # per channel, on the judged trials, rad
    judged_rms_after: dict[str, float] = field(default_factory=dict)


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
    outputs = shared_outputs(fit_trials + heldout_trials)
    ctx = context_from_trials(model, fit_trials, exotendons)
    known_residual = ctx.residual              # what the nominal model and the known effects leave
    for inst in base:
        known_residual = known_residual - _tau_of(ctx, inst)
    t_screen = time.perf_counter() - t_start

    nominal_r = fitting_residuals(model, exotendons, base, fit_trials, outputs)
    nominal_held, nominal_rms = (residuals_and_rms(model, exotendons, base, heldout_trials, outputs) if use_heldout
                                 else (None, {}))
    # where a load cell measures the finger-side tension, the transmission is not an angle effect
    load_cells = {e for e in exotendons if all(e in t.finger_tension_N for t in fit_trials + heldout_trials)}
    judged = heldout_trials if use_heldout else fit_trials
    nominal_fit_full, fit_rms = residuals_and_rms(model, exotendons, base, fit_trials, outputs)
    noise = estimate_noise(nominal_held if use_heldout else nominal_fit_full,
                           len(judged[0].time_s), 1.0 / float(np.median(np.diff(judged[0].time_s))))
    repeated = noise_from_repeats(fit_trials + heldout_trials, outputs)
    if repeated is not None:          # trials that repeat one input: the noise's size from their differences
        noise = noise.with_repeats(*repeated)
    sigma = noise.sd
    unexercised = use_heldout and heldout_unexercised(fit_rms, nominal_rms, sigma)
    if unexercised:         # judged on the fitting trials, as without held-out ones (the noise: the held-out's)
        heldout_trials, use_heldout, nominal_held, nominal_rms = [], False, None, {}
    nominal = Candidate([], {}, float(nominal_r @ nominal_r), len(nominal_r), 0, nominal_held, nominal_rms)
    setting = Setting(model=model, exotendons=exotendons, base=base, ctx=ctx, residual=known_residual,
                      fit_trials=fit_trials, heldout_trials=heldout_trials, outputs=outputs, use_heldout=use_heldout,
                      noise=noise, load_cells=load_cells, effects=effects, n_refine=n_refine, progress=progress,
                      t_start=t_start)
    pool = JobPool(workers, max_jobs=n_refine)
    finished = False
    try:
        ev = Evaluator(model, exotendons, fit_trials, heldout_trials, outputs, pool)
        if at_noise_floor(nominal, use_heldout, sigma):    # nothing above the noise to explain: no effect can gain
            path = Path([], [], nominal, known_residual, [{"step": 1, "best": None, "significant": False, "reason":
                        "the nominal model is at the sensor-noise floor: no effect can gain MIN_GAIN"}], [], [])
        else:
            path = greedy(ev, setting, nominal, max_effects)
            # a greedy path that leaves the data unexplained may have taken a proxy first: the path
            # through step 1's runner-up is tried, and the one with the lower held-out error kept
            alternatives = [c for c in path.first_refined[1:1 + ALTERNATIVE_PATHS]
                            if significant(nominal, c, use_heldout, noise)]
            if max_effects > 1 and not explained(path.current, sigma, use_heldout) and alternatives:
                tried = [{"first": path.chosen[0].as_dict() if path.chosen else None, "score": score(path.current, use_heldout)}]
                for alternative in alternatives:
                    other = greedy(ev, setting, nominal, max_effects, first=alternative)
                    tried.append({"first": alternative.new.as_dict(), "score": score(other.current, use_heldout)})
                    if score(other.current, use_heldout) < score(path.current, use_heldout):
                        path = other
                setting.record(path, {"step": "alternative paths", "tried": tried,
                                   "kept": path.chosen[0].as_dict() if path.chosen else None})
        finished = True
    finally:
        pool.close() if finished else pool.kill()
    chosen = path.chosen
    after_rms = (path.current.heldout_rms if use_heldout
                 else residuals_and_rms(model, exotendons, base + chosen, fit_trials, outputs)[1])
    return Diagnosis(outputs=outputs, effects=chosen, sd=path.chosen_sd, nominal=nominal, final=path.current,
                     candidates=path.table, runner_up=path.runner_up, distinguishable=path.distinguishable,
                     steps=path.steps, timing_s={"screen": t_screen, "total": time.perf_counter() - t_start},
                     noise_sd_rad=sigma, noise=noise.as_dict(),
                     forms=[f for f in path.forms
                            if any(f["location"] == e.location and f["chosen"] == e.name for e in chosen)],
                     heldout_unexercised=unexercised, judged_rms_before=nominal_rms if use_heldout else fit_rms,
                     judged_rms_after=after_rms)


@dataclass(kw_only=True)
class Setting:
    """What every step of a diagnosis shares (read, never changed): the model and its known ``base``
    effects, the screening context, the screening ``residual`` those leave, the trials, the noise."""
    model: mujoco.MjModel
    exotendons: list[str]
    base: list[EffectInstance]
    ctx: ScreenContext
    residual: np.ndarray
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

    def record(self, path: "Path", step: dict) -> None:
        """Append a step's record, with the seconds since the diagnosis began."""
        path.steps.append(step | {"elapsed_s": time.perf_counter() - self.t_start})


@dataclass
class Path:
    """One sequence of named effects: the effects, their SDs, the best candidate (all of them fitted),
    the screening residual they leave, the steps' records, the candidates table, the form selections and
    step 1's refined candidates."""
    chosen: list[EffectInstance]
    chosen_sd: list[dict[str, float]]
    current: Candidate
    residual: np.ndarray
    steps: list[dict]
    table: list[dict]
    forms: list[dict]
    runner_up: dict | None = None
    distinguishable: bool = True
    first_refined: list[Candidate] = field(default_factory=list)


def greedy(ev: Evaluator, st: Setting, nominal: Candidate, max_effects: int, first: Candidate | None = None) -> Path:
    """Steps 1.. of the module docstring from the nominal model: screen, refine, choose the form, add the
    best effect while it is significant; then the joint refit. ``first``: step 1's effect is given (an
    alternative path), its form chosen as in any step."""
    ctx, use_heldout, noise = st.ctx, st.use_heldout, st.noise
    path = Path([], [], nominal, st.residual, [], [], [])
    for step in range(max_effects):
        if step == 0 and first is not None:
            refined, top = [first], []
        else:
            candidates = screened(st, path.chosen, path.residual)
            top = distinct_top(candidates, st.n_refine)
            jobs = [(st.model, st.exotendons, st.base + path.chosen, s.instance(), st.fit_trials, st.heldout_trials,
                     st.outputs) for s in top]
            refined = ev.map(refine, jobs)
            if st.progress:
                st.progress(step, len(refined))
            for s, c in zip(top, refined):
                path.table.append({"name": c.new.name, "location": c.new.location, "step": step + 1,
                                   "screen_reduction": s.reduction, "score": score(c, use_heldout), "bic": c.bic,
                                   "heldout_rms": float(np.sqrt(c.heldout_mse)) if use_heldout else None,
                                   "parameters": c.new.parameters})
            for s in candidates[len(top):]:
                path.table.append({"name": s.name, "location": s.location, "step": step + 1,
                                   "screen_reduction": s.reduction, "score": None, "bic": None, "heldout_rms": None,
                                   "parameters": s.parameters})
        refined.sort(key=lambda c: score(c, use_heldout))
        for k in range(min(FORM_CANDIDATES, len(refined))):     # the best FORM_CANDIDATES, each in its best form
            chosen_form, selection = select_form(ev, st.model, st.exotendons, st.base + path.chosen, refined[k],
                                                  st.fit_trials, st.heldout_trials, st.outputs, use_heldout, noise)
            if selection:
                path.forms.append(selection)
                refined[k] = chosen_form
        refined.sort(key=lambda c: score(c, use_heldout))
        if step == 0:
            path.first_refined = list(refined)
        best = refined[0]
        gains = significant(path.current, best, use_heldout, noise)
        st.record(path, {"step": step + 1, "best": best.new.as_dict(), "significant": gains,
                           "score_before": score(path.current, use_heldout), "score_after": score(best, use_heldout)}
                          | ({"given": True} if step == 0 and first is not None else {}))
        if not gains:
            break
        if len(refined) > 1:
            second = refined[1]
            z = (paired_z(second.heldout_r, best.heldout_r, noise) if use_heldout
                 else (second.bic - best.bic) / 2.0)
            step_runner_up = {"name": second.new.name, "location": second.new.location,
                              "parameters": second.new.parameters, "score": score(second, use_heldout),
                              "heldout_rms": float(np.sqrt(second.heldout_mse)) if use_heldout else None,
                              "z_behind": float(z)}
            path.steps[-1] |= {"runner_up": step_runner_up, "distinguishable": bool(z >= Z_DISTINCT)}
            if step == 0:
                path.runner_up = step_runner_up
            path.distinguishable = path.distinguishable and bool(z >= Z_DISTINCT)
        path.chosen.append(simplest(best.new, best.sd))
        path.chosen_sd.append(best.sd)
        path.current = best
        path.residual = path.residual - _tau_of(ctx, best.new)
        if at_noise_floor(path.current, use_heldout, noise.sd):
            st.record(path, {"step": step + 2, "best": None, "significant": False,
                               "reason": "the remaining gap is at the sensor-noise floor: no effect can gain MIN_GAIN"})
            break
    if len(path.chosen) > 1:
        path.current, path.chosen, path.chosen_sd, joint = refit_jointly(
            st.model, st.exotendons, st.base, path.chosen, path.chosen_sd, path.current, st.fit_trials,
            st.heldout_trials, st.outputs, use_heldout, ev)
        st.record(path, joint)
        reselect_forms(ev, st, path)
        if not explained(path.current, noise.sd, use_heldout) and swap_effects(ev, st, path):
            reselect_forms(ev, st, path)
    return path


def screened(st: Setting, named_effects: list[EffectInstance], residual: np.ndarray) -> list[ScreenResult]:
    """The screening of ``residual``, less the effects already named (any form of their family at
    their location) and the transmission effects of exotendons whose finger-side tension is measured."""
    taken = {(family_of(e.name), e.location) for e in named_effects}
    return [s for s in screen(st.ctx, st.effects, residual) if (family_of(s.name), s.location) not in taken
            and not (s.name in TRANSMISSION_EFFECTS and s.location in st.load_cells)]


def swap_effects(ev: Evaluator, st: Setting, path: Path) -> bool:
    """Stepwise selection's swap, for a path that leaves the data unexplained: an effect named early, while
    the others were missing, may be a proxy (a wide passive-stiffness curve for a joint offset beside a
    strap's compliance). For each named effect, the inverse-dynamics residual less the *other* named
    effects' forces is screened again; the best SWAP_CANDIDATES effects not yet named are each fitted
    together with the others (:func:`.fit.refine_jointly`, from their current values) and the best replaces it
    where it scores better. True where an effect was replaced."""
    ctx, use_heldout = st.ctx, st.use_heldout
    swapped = False
    for i in range(len(path.chosen)):
        if explained(path.current, st.noise.sd, use_heldout):
            break
        others = [e for j, e in enumerate(path.chosen) if j != i]
        residual = st.residual - sum(_tau_of(ctx, e) for e in others)
        top = screened(st, path.chosen, residual)[:SWAP_CANDIDATES]
        fits = ev.map(refine_jointly, [(st.model, st.exotendons, st.base, others + [s.instance()],
                                        st.fit_trials, st.heldout_trials, st.outputs, JOINT_REFIT_NFEV)
                                       for s in top])
        if not fits:
            continue
        fits.sort(key=lambda f: score(f[0], use_heldout))
        best, sds = fits[0]
        kept = score(best, use_heldout) < score(path.current, use_heldout)
        record = {"step": "swap", "replaced": path.chosen[i].as_dict(), "kept": bool(kept),
                  "tried": [{"effect": f.new.as_dict(), "score": score(f, use_heldout)} for f, _ in fits],
                  "score_before": score(path.current, use_heldout), "score_after": score(best, use_heldout)}
        if kept:        # its runner-up: the effect it replaces or the other one tried, whichever scores better
            rival = min([path.current] + [f for f, _ in fits[1:]], key=lambda c: score(c, use_heldout))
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
                path.chosen[j] = simplest(inst, sd)
                path.chosen_sd[j] = sd
            path.current = best
            swapped = True
    path.residual = st.residual - sum(_tau_of(ctx, e) for e in path.chosen)
    return swapped


def reselect_forms(ev: Evaluator, st: Setting, path: Path) -> None:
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
        chosen_form, selection = select_form(ev, st.model, st.exotendons, st.base + others, as_last,
                                              st.fit_trials, st.heldout_trials, st.outputs, st.use_heldout, st.noise,
                                              refit_best=True)
        if selection is None:
            continue
        path.forms = [f for f in path.forms if f["location"] != inst.location] + [selection | {"reselected": True}]
        changed = chosen_form.new.name != inst.name
        st.record(path, {"step": "form reselection", "location": inst.location, "was": inst.name,
                           "chosen": chosen_form.new.name, "changed": bool(changed)})
        if score(chosen_form, st.use_heldout) < score(current, st.use_heldout):
            path.chosen[i] = simplest(chosen_form.new, chosen_form.sd)
            path.chosen_sd[i] = chosen_form.sd
            path.current = chosen_form


def refit_jointly(model, exotendons, base, chosen, chosen_sd, current: Candidate, fit_trials, heldout_trials,
                   outputs, use_heldout: bool, evaluator: Evaluator | None = None):
    """The named effects were fitted one after another, each with the ones before it fixed: refit all of
    their parameters together, started from those values, and keep the joint fit where it scores better
    (held-out error; BIC without held-out trials; the same parameters, so no penalty)."""
    joint, sds = refine_jointly(model, exotendons, base, chosen, fit_trials, heldout_trials, outputs,
                                max_nfev=JOINT_REFIT_NFEV, evaluator=evaluator)
    kept = score(joint, use_heldout) < score(current, use_heldout)
    record = {"step": "joint refit", "effects": [e.as_dict() for e in joint.effects[len(base):]], "kept": bool(kept),
              "score_before": score(current, use_heldout), "score_after": score(joint, use_heldout)}
    if not kept:
        return current, chosen, chosen_sd, record
    refitted = [simplest(e, sd) for e, sd in zip(joint.effects[len(base):], sds)]
    return joint, refitted, sds, record


def distinct_top(screened: list[ScreenResult], n: int) -> list[ScreenResult]:
    return screened[:n]
