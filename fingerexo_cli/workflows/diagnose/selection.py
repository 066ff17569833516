"""The select stage of a diagnosis: which fitted candidate is named, in which functional form, and
when the data say no more.

An effect is named only if it lowers the held-out mean squared error significantly: by more than
MIN_GAIN of it and by more than Z_SIGNIFICANT times the spread that the sensor noise alone gives that
gain (:func:`paired_z`; the noise's size and its correlation, white or not, are estimated from the
residuals: :mod:`.noise`). The runner-up is "within the noise" when the same z against the winner is
below Z_DISTINCT: the data cannot tell the two apart, and both are reported. Between the forms of an
effect, a form with more parameters must earn them (:func:`form_significant`); a nested form at its base
values is its family's simpler form (:func:`simplest`). A channel is explained when its held-out gap is
within EXPLAINED_FACTOR x the noise floor.
"""

from __future__ import annotations

import numpy as np

from fingerexo_cli.model.effects import LIBRARY, EffectInstance, family_of, forms_of
from fingerexo_cli.workflows.diagnose.evaluate import Evaluator
from fingerexo_cli.workflows.diagnose.fit import Candidate, refine, score
from fingerexo_cli.workflows.diagnose.noise import NoiseModel, gain_sd

MIN_GAIN = 0.05
Z_SIGNIFICANT = 4.0
Z_DISTINCT = 2.0
EXPLAINED_FACTOR = 1.5       # a channel is explained when its held-out gap is within this x the noise floor


def paired_z(r_a: np.ndarray, r_b: np.ndarray, noise: NoiseModel) -> float:
    """z that model b fits better than model a on held-out residuals r = measured - simulated: the gain
    mean(r_a^2 - r_b^2) over the spread that the sensor noise alone gives it, for noise that may be
    correlated (:func:`.noise.gain_sd`; white noise: 2 sigma rms(r_a - r_b) / sqrt(N))."""
    spread = gain_sd(noise, r_b, r_a - r_b)
    gain = float(np.mean(r_a**2 - r_b**2))
    if spread == 0:
        return 0.0 if gain == 0 else float(np.sign(gain) * np.inf)
    return gain / spread


def explained(c: Candidate, sigma: float, use_heldout: bool) -> bool:
    """Every channel's held-out RMS within EXPLAINED_FACTOR x the noise SD (the report's ``explained``)."""
    if not use_heldout or not c.heldout_rms:
        return True
    return max(c.heldout_rms.values()) <= EXPLAINED_FACTOR * sigma


BASE_TOLERANCE = 0.01     # of a parameter's range: a nested form this close to its base value is the base form
BOUND_TOLERANCE = 1e-3    # of a parameter's range: a fitted value this close to a limit of its range sits on it


def at_limits(effects: list[EffectInstance]) -> list[str]:
    """The fitted parameters that sit on a limit of the library's range for them (within BOUND_TOLERANCE of
    it), one line each: the fit asks for more than the effect's form allows, which says that what the data
    show is not that effect as the library has it. A limit at the parameter's neutral value is not counted
    (0: the effect off; a nested form's base value: its simpler form, :func:`simplest`)."""
    pinned = []
    for inst in effects:
        effect = LIBRARY[inst.name]
        base = effect.base_values()
        for p in effect.params:
            value = inst.parameters.get(p.name)
            if value is None:
                continue
            for limit in (p.lo, p.hi):
                neutral = limit == 0.0 or base.get(p.name) == limit
                if not neutral and abs(value - limit) <= BOUND_TOLERANCE * (p.hi - p.lo):
                    pinned.append(f"{inst.name} at {inst.location}: {p.name} = {value:.4g} on its limit {limit:g}")
    return pinned


def simplest(inst: EffectInstance, sd: dict[str, float]) -> EffectInstance:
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


def select_form(ev: Evaluator, model, exotendons, base, best: Candidate, fit_trials, heldout_trials, outputs,
                 use_heldout: bool, noise: NoiseModel, refit_best: bool = False) -> tuple[Candidate, dict | None]:
    """Model selection between the functional forms of the best candidate's effect (tendon friction:
    linear or capstan): every other form is fitted at the same location (started from the best's
    parameter where the forms have one each, else from the shared parameters and the point where the
    form is its family's screened one; such a form is also fitted from its typical values, and the better
    of the two fits kept), and, from the form with the fewest parameters up, a form with more parameters
    is kept only where it lowers the held-out error significantly (:func:`form_significant`), one with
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
        best = min(best, refit, key=lambda c: score(c, use_heldout))
    fits = {}
    for c in sorted(others, key=lambda c: score(c, use_heldout)):    # each form's best start
        fits.setdefault(c.new.name, c)
    ranked = sorted([best, *fits.values()], key=lambda c: score(c, use_heldout))

    def behind(c: Candidate, lead: Candidate) -> float:
        return paired_z(c.heldout_r, lead.heldout_r, noise) if use_heldout else (c.bic - lead.bic) / 2.0

    def n_params(c: Candidate) -> int:
        return len(LIBRARY[c.new.name].params)

    # from the simplest form up: a form with more parameters must beat the kept one as an effect must
    # beat the model without it (significant), one with as many must score better
    winner, *richer = sorted(ranked, key=lambda c: (n_params(c), score(c, use_heldout)))
    for c in richer:
        if (form_significant(winner, c, use_heldout, noise) if n_params(c) > n_params(winner)
                else score(c, use_heldout) < score(winner, use_heldout)):
            winner = c
    second = next(c for c in ranked if c is not winner)
    z = behind(second, winner) if winner is ranked[0] else -behind(winner, ranked[0])
    evidence = [{"form": c.new.name, "parameters": c.new.parameters, "score": score(c, use_heldout), "bic": c.bic,
                 "heldout_rms": float(np.sqrt(c.heldout_mse)) if use_heldout else None} for c in ranked]
    return winner, {"family": family_of(best.new.name), "location": best.new.location, "chosen": winner.new.name,
                    "forms": evidence, "z_behind": float(z), "distinguishable": bool(z >= Z_DISTINCT),
                    "judged_on": "held-out error" if use_heldout else "BIC"}


def form_significant(simple: Candidate, rich: Candidate, use_heldout: bool, noise: NoiseModel) -> bool:
    """A form with more parameters earns them: its held-out gain over the simpler form is more than
    Z_SIGNIFICANT noise SDs and more than MIN_GAIN of what the simpler form leaves above the noise floor
    (mse - sigma^2; an effect's own test compares with the whole mse, which at 1 deg of noise is mostly
    noise). Without held-out trials: BIC, as for an effect."""
    if not use_heldout:
        return significant(simple, rich, use_heldout, noise)
    gain = simple.heldout_mse - rich.heldout_mse
    excess = max(simple.heldout_mse - noise.sd**2, 0.0)
    return bool(gain > MIN_GAIN * excess and paired_z(simple.heldout_r, rich.heldout_r, noise) > Z_SIGNIFICANT)


def at_noise_floor(c: Candidate, use_heldout: bool, sigma: float) -> bool:
    """No further effect can lower the mean squared error by MIN_GAIN: at most mse - sigma^2 is left."""
    mse = c.heldout_mse if use_heldout else c.sse_fit / c.n_fit
    return bool(mse - sigma**2 < MIN_GAIN * mse)


def heldout_unexercised(fit_rms: dict[str, float], heldout_rms: dict[str, float], sigma: float) -> bool:
    """The held-out trials cannot judge: each of their channels is within EXPLAINED_FACTOR x the noise floor
    ``sigma`` while some channel of the fitting trials is above it (the held-out inputs do not exercise
    what the fitting trials show, e.g. a muscle's passive force on a path that keeps it slack). Judging
    on them would call a gap the fitting trials show ``none``."""
    floor = EXPLAINED_FACTOR * sigma
    return bool(heldout_rms and max(heldout_rms.values()) <= floor and max(fit_rms.values()) > floor)


def significant(before: Candidate, after: Candidate, use_heldout: bool, noise: NoiseModel) -> bool:
    if use_heldout:
        gain = 1.0 - after.heldout_mse / before.heldout_mse
        return bool(gain > MIN_GAIN and paired_z(before.heldout_r, after.heldout_r, noise) > Z_SIGNIFICANT)
    return bool(before.bic - after.bic > 10.0 * np.log(before.n_fit))
