"""Functional forms and pairs: tendon friction in the capstan form is named as tendon friction at the
right exotendon, its form chosen over the linearised one with the evidence, and the gap closes to the
noise floor; a cubic passive stiffness likewise against the double-exponential form; a Coulomb
friction beside a stronger non-linear stiffness at another joint: both named. With two effects named, a
form chosen while the other effect was missing is chosen again (linear tendon friction beside a strap's
compliance, first named as a capstan), and a proxy named first (a wide passive-stiffness curve for a joint
offset beside a strap's compliance) is swapped for the effect it stands for.
The first forms (linear tendon friction, plain Coulomb friction) must be named in their own form, not
as their second one: test_identify.py's matrix cases require it (``named_exactly``)."""

from __future__ import annotations

import numpy as np
import pytest

from fingerexo_cli.model.effects import LIBRARY, CableLosses, EffectInstance, family_of, forms_of, make_plan
from fingerexo_cli.batch.executors import JobPool
from fingerexo_cli.workflows.diagnose import identify, selection
from fingerexo_cli.workflows.diagnose.evaluate import fitting_residuals
from fingerexo_cli.workflows.diagnose.identify import diagnose
from fingerexo_cli.workflows.diagnose.noise import estimate as estimate_noise
from fingerexo_cli.workflows.diagnose.screen import context_from_trials
from fingerexo_cli.workflows.diagnose.run import EXPLAINED_FACTOR
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.workflows.diagnose.where import shared_outputs
from fingerexo_cli.workflows.diagnose.matrix import rig_model

EXO = ["TFD", "TFP", "TE"]
DURATION_S = 4.0


@pytest.fixture(scope="module")
def model():
    return rig_model()


def _diagnose(model, hidden, noise_deg=0.2, duration_s=DURATION_S):
    fit = [synthesize(model, EXO, duration_s, noise_deg=noise_deg, seed=s, effects=hidden) for s in (11, 12)]
    held = [synthesize(model, EXO, duration_s, noise_deg=noise_deg, seed=13, effects=hidden)]
    return diagnose(model, EXO, fit, held, workers=2)


def test_the_capstan_friction_law_and_its_linear_limit(model):
    """Euler-Eytelwein: the finger gets T e^-a while the motor reels in (friction T (1 - e^-a)) and T e^a
    while the finger draws the cable out (T (e^a - 1)); for small a both are the linear form's a T."""
    plan = make_plan(model, EXO, [EffectInstance("tendon_friction_capstan", "TFP", {"mu_wrap": 0.6})])
    tension, speed = np.array([0.0, 10.0, 0.0]), np.array([0.0, -0.01, 0.0])
    np.testing.assert_allclose(plan.cables.friction_N(tension, speed)[1], 10.0 * (1 - np.exp(-0.6)))
    np.testing.assert_allclose(plan.cables.friction_N(tension, -speed)[1], 10.0 * (np.exp(0.6) - 1))
    small = CableLosses(mu=np.zeros(3), wrap=np.array([0.0, 1e-4, 0.0]), slack_N=np.zeros(3), slack_smooth_N=np.zeros(3))
    linear = CableLosses(mu=np.array([0.0, 1e-4, 0.0]), wrap=np.zeros(3), slack_N=np.zeros(3), slack_smooth_N=np.zeros(3))
    for v in (speed, -speed):
        np.testing.assert_allclose(small.friction_N(tension, v), linear.friction_N(tension, v), rtol=1e-4)
    assert family_of("tendon_friction_capstan") == "tendon_friction"
    assert forms_of("tendon_friction") == ["tendon_friction", "tendon_friction_capstan"]
    assert forms_of("coulomb_friction") == ["coulomb_friction", "coulomb_friction_stribeck"]
    assert not LIBRARY["tendon_friction_capstan"].screened


def test_capstan_friction_is_named_as_tendon_friction_at_its_exotendon_and_closes_to_the_noise(model):
    d = _diagnose(model, [EffectInstance("tendon_friction_capstan", "TFP", {"mu_wrap": 0.6})])
    assert [(family_of(e.name), e.location) for e in d.effects] == [("tendon_friction", "TFP")]
    assert d.effects[0].name == "tendon_friction_capstan"
    assert d.effects[0].parameters["mu_wrap"] == pytest.approx(0.6, rel=0.1)
    [selection] = d.forms
    assert selection["chosen"] == "tendon_friction_capstan" and selection["distinguishable"]
    rms = {f["form"]: f["heldout_rms"] for f in selection["forms"]}
    assert rms["tendon_friction"] > 2 * rms["tendon_friction_capstan"]      # the linear form does not fit
    floor = EXPLAINED_FACTOR * d.noise_sd_rad
    assert max(d.final.heldout_rms.values()) <= floor, (d.final.heldout_rms, floor)   # at the noise floor


def test_a_cubic_passive_stiffness_is_named_in_its_own_form_and_closes_to_the_noise(model):
    """A passive moment of another shape than the library's double exponential (a cubic hardening
    spring about the resting angle, stiffening over the whole range): named as passive stiffness at its
    joint, the cubic form chosen over the double exponential with the evidence (measured: held-out RMS
    0.20 against 0.24 deg, 17 noise SDs), k3 within 10 %, the gap at the noise floor."""
    assert forms_of("nonlinear_passive_stiffness") == ["nonlinear_passive_stiffness", "nonlinear_passive_stiffness_cubic"]
    d = _diagnose(model, [EffectInstance("nonlinear_passive_stiffness_cubic", "pip", {"k3_Nm_per_rad3": 0.007})])
    assert [(e.name, e.location) for e in d.effects] == [("nonlinear_passive_stiffness_cubic", "pip")]
    assert d.effects[0].parameters["k3_Nm_per_rad3"] == pytest.approx(0.007, rel=0.1)
    [selection] = d.forms
    assert selection["chosen"] == "nonlinear_passive_stiffness_cubic" and selection["distinguishable"]
    floor = EXPLAINED_FACTOR * d.noise_sd_rad
    assert max(d.final.heldout_rms.values()) <= floor, (d.final.heldout_rms, floor)


def test_coulomb_friction_beside_a_stronger_stiffness_at_another_joint_is_named_too(model):
    hidden = [EffectInstance("coulomb_friction", "mcp", {"f_Nm": 1.5e-3}),
              EffectInstance("nonlinear_passive_stiffness", "pip", {"k_ext_Nm": 0.015, "k_flex_Nm": 0.015, "width_rad": 0.3})]
    d = _diagnose(model, hidden, noise_deg=0.4)
    assert {(e.name, e.location) for e in d.effects} == {("coulomb_friction", "mcp"), ("nonlinear_passive_stiffness", "pip")}
    friction = next(e for e in d.effects if e.name == "coulomb_friction")
    assert friction.parameters["f_Nm"] == pytest.approx(1.5e-3, rel=0.1)
    # each named effect has its own runner-up; distinguishable only if every step's choice is
    named_steps = [s for s in d.steps if s.get("significant")]
    assert len(named_steps) == 2 and all("runner_up" in s for s in named_steps)
    assert d.distinguishable == all(s["distinguishable"] for s in named_steps)
    friction_step = next(s for s in named_steps if s["best"]["name"] == "coulomb_friction")
    assert friction_step["runner_up"]["z_behind"] > 0
    # the two were refitted together at the end, and kept only where that scored better
    [joint] = [s for s in d.steps if s["step"] == "joint refit"]
    assert joint["kept"] == (joint["score_after"] < joint["score_before"])
    assert d.final.heldout_mse <= min(s["score_after"] for s in named_steps)



def _named_path(model, hidden, named, noise_deg=0.2, duration_s=DURATION_S):
    """The setting of a diagnosis of trials with ``hidden`` effects and a path that has named ``named``
    (not fitted: the values a proxy took in the matrix), for the steps after the greedy ones."""
    fit = [synthesize(model, EXO, duration_s, noise_deg=noise_deg, seed=s, effects=hidden) for s in (11, 12)]
    held = [synthesize(model, EXO, duration_s, noise_deg=noise_deg, seed=13, effects=hidden)]
    outputs = shared_outputs(fit + held)
    ctx = context_from_trials(model, fit, EXO)
    noise = estimate_noise(identify.residuals(model, EXO, [], held, outputs), len(held[0].time_s), 100.0)
    st = identify.Setting(model=model, exotendons=EXO, base=[], ctx=ctx, residual=ctx.residual, fit_trials=fit,
                          heldout_trials=held, outputs=outputs, use_heldout=True, noise=noise, load_cells=set(),
                          effects=None, n_refine=4)
    r_fit = fitting_residuals(model, EXO, named, fit, outputs)
    current = identify.Candidate(list(named), {}, float(r_fit @ r_fit), len(r_fit), 0,
                                 *identify.residuals_and_rms(model, EXO, named, held, outputs))
    left = ctx.residual - sum(LIBRARY[e.name].tau(ctx, e.location, LIBRARY[e.name].defaults() | e.parameters)
                              for e in named)
    path = identify.Path(list(named), [{} for _ in named], current, left, [], [], [])
    return st, path


def test_a_form_chosen_while_the_other_effect_was_missing_is_chosen_again(model):
    """Linear tendon friction beside a strap's compliance: in the matrix the friction's form was chosen in
    step 1, with the compliance still missing, and came out as a capstan (held-out RMS 0.34 against 0.22
    deg for the linear form once the compliance was named). Chosen again with the compliance in the model,
    every form refitted on that base: the linear form, mu within 10 %, the data explained."""
    hidden = [EffectInstance("tendon_friction", "TFP", {"mu": 0.3}),
              EffectInstance("interface_compliance", "exo_mid", {"k_Nm_per_rad": 0.03})]
    st, path = _named_path(model, hidden, [EffectInstance("tendon_friction_capstan", "TFP", {"mu_wrap": 0.32}),
                                           EffectInstance("interface_compliance", "exo_mid", {"k_Nm_per_rad": 0.027})])
    before = path.current.heldout_mse
    pool = JobPool(2, max_jobs=4)
    try:
        identify.reselect_forms(identify.Evaluator(model, EXO, st.fit_trials, st.heldout_trials, st.outputs, pool),
                                 st, path)
    finally:
        pool.close()
    friction = next(e for e in path.chosen if family_of(e.name) == "tendon_friction")
    assert friction.name == "tendon_friction" and friction.parameters["mu"] == pytest.approx(0.3, rel=0.1)
    assert {s["location"] for s in path.steps if s["step"] == "form reselection"} == {"TFP", "exo_mid"}
    assert path.current.heldout_mse < before
    assert selection.explained(path.current, st.noise.sd, True), path.current.heldout_rms


def test_a_proxy_named_first_is_swapped_for_the_effect_it_stands_for(model):
    """A PIP joint offset (a constant moment k_pip delta) beside a strap's compliance: in the matrix step 1
    named a passive-stiffness curve at PIP at its widest (w = 1 rad, nearly constant over the visited range),
    and the path ended unexplained. Screened again with the compliance's force removed, the offset is
    the best candidate; fitted together with the compliance it replaces the curve: both named at their
    values (10 %), the data explained, the swap recorded with its runner-up."""
    hidden = [EffectInstance("interface_compliance", "exo_mid", {"k_Nm_per_rad": 0.03}),
              EffectInstance("joint_offset", "pip", {"delta_rad": 0.15})]
    proxy = EffectInstance("nonlinear_passive_stiffness", "pip", {"k_ext_Nm": 0.0037, "k_flex_Nm": 0.0, "width_rad": 1.0})
    st, path = _named_path(model, hidden, [proxy, EffectInstance("interface_compliance", "exo_mid", {"k_Nm_per_rad": 0.023})])
    assert not selection.explained(path.current, st.noise.sd, True)       # the proxy leaves a gap
    pool = JobPool(2, max_jobs=4)
    try:
        ev = identify.Evaluator(model, EXO, st.fit_trials, st.heldout_trials, st.outputs, pool)
        swapped = identify.swap_effects(ev, st, path)
    finally:
        pool.close()
    assert swapped
    named = {e.name: e for e in path.chosen}
    assert set(named) == {"joint_offset", "interface_compliance"}
    assert named["joint_offset"].location == "pip"
    assert named["joint_offset"].parameters["delta_rad"] == pytest.approx(0.15, rel=0.1)
    assert named["interface_compliance"].parameters["k_Nm_per_rad"] == pytest.approx(0.03, rel=0.1)
    assert selection.explained(path.current, st.noise.sd, True), path.current.heldout_rms
    [swap] = [s for s in path.steps if s["step"] == "swap" and s["kept"]]
    assert swap["replaced"]["name"] == "nonlinear_passive_stiffness" and swap["runner_up"]["z_behind"] > 0


@pytest.mark.parametrize("name, base", [(n, LIBRARY[n].base_values()) for n in LIBRARY if LIBRARY[n].base_values()])
def test_a_nested_form_at_its_base_value_is_reported_as_the_simpler_form(name, base):
    """Every nested form, its extra parameters at their base values to within rounding (a Stribeck ratio of
    1.0002): reported as its family's screened form, with the parameters they share; off its base (by more
    than 2 SD and 1 % of the range) it stays the nested form."""
    effect = LIBRARY[name]
    at_base = {p.name: base.get(p.name, p.typical) for p in effect.params}
    nudged = {k: v + (2e-4 * (p.hi - p.lo) if k in base else 0.0) for (k, v), p in zip(at_base.items(), effect.params)}
    simpler = selection.simplest(EffectInstance(name, "loc", nudged), {})
    family = family_of(name)
    assert simpler.name == family and set(simpler.parameters) == {p.name for p in LIBRARY[family].params}
    away = {k: v + (0.2 * (p.hi - p.lo) if k in base else 0.0) for (k, v), p in zip(at_base.items(), effect.params)}
    assert selection.simplest(EffectInstance(name, "loc", away), {k: 0.01 * abs(v) for k, v in away.items()}).name == name
