"""Noise that is not white (``workflows/diagnose/noise.py``): its size is estimated under a model gap for
white and low-pass-filtered noise; the gain's spread grows with the noise's correlation; and on clean
data with low-pass noise and slow drift the workflow names no effect."""

from __future__ import annotations

import numpy as np
import pytest

from fingerexo_cli.workflows.diagnose import noise as N
from fingerexo_cli.workflows.diagnose.screen import robust_noise_sd
from fingerexo_cli.workflows.diagnose.matrix import rig_model, run_matrix_case

EXO = ["TFD", "TFP", "TE"]
RATE_HZ = 100.0
SD = np.deg2rad(0.4)


def _residual(rng, cutoff_hz=None, drift_sd=0.0, gap_deg=2.0, n_channels=3, duration_s=10.0):
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    gap = np.deg2rad(gap_deg) * (np.sin(2 * np.pi * 0.4 * t) + 0.5 * np.sin(2 * np.pi * 0.9 * t + 1.0))
    parts = [gap + N.colored(rng, len(t), SD, RATE_HZ, cutoff_hz, drift_sd) for _ in range(n_channels)]
    return np.concatenate(parts), len(t)


@pytest.mark.parametrize("cutoff_hz", [None, 10.0, 5.0])
def test_the_noise_size_is_found_under_a_model_gap_white_or_low_passed(cutoff_hz):
    r, block = _residual(np.random.default_rng(1), cutoff_hz)
    estimate = N.estimate(r, block, RATE_HZ)
    assert estimate.sd == pytest.approx(SD, rel=0.15)
    assert estimate.as_dict()["white"] == (cutoff_hz is None)
    second_differences = robust_noise_sd(np.diff(r.reshape(-1, block), n=2, axis=1).ravel())
    if cutoff_hz == 5.0:                 # what the white-noise estimate made of it: a tenth of the truth
        assert second_differences < 0.2 * SD


def test_the_gains_spread_is_the_white_value_for_white_noise_and_larger_for_correlated_noise():
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 10.0, 1.0 / RATE_HZ)
    d = np.tile(np.deg2rad(0.3) * np.sin(2 * np.pi * 0.3 * t), 3)
    spreads = {}
    for name, kw in {"white": {}, "low-pass": {"cutoff_hz": 5.0}, "drift": {"cutoff_hz": 5.0, "drift_sd": SD}}.items():
        r, block = _residual(rng, gap_deg=0.0, **kw)
        noise = N.estimate(r, block, RATE_HZ)
        white = 2 * noise.sd * np.sqrt(np.mean(d**2)) / np.sqrt(len(d))
        spreads[name] = N.gain_sd(noise, r, d) / white
    assert spreads["white"] == pytest.approx(1.0, abs=0.25)
    assert spreads["low-pass"] > 1.5 and spreads["drift"] > spreads["low-pass"]


def test_the_spread_matches_the_gains_scatter_over_noise_draws():
    """Monte Carlo: the gain 2 mean(n d) over 400 draws of low-pass noise n has the SD gain_sd predicts."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 10.0, 1.0 / RATE_HZ)
    d = np.deg2rad(0.3) * np.sin(2 * np.pi * 0.3 * t)
    gains, predicted = [], []
    for _ in range(400):
        n = N.colored(rng, len(t), SD, RATE_HZ, 5.0)
        gains.append(2 * np.mean(n * d))
        predicted.append(N.gain_sd(N.estimate(n, len(t), RATE_HZ), n, d))
    assert np.std(gains) == pytest.approx(np.median(predicted), rel=0.3)


def test_coloured_noise_on_clean_data_names_no_effect_in_at_least_9_of_10_seeds():
    """0.4 deg of noise low-pass filtered at 5 Hz plus 0.2 deg of slow drift, no hidden effect."""
    model = rig_model()
    named = []
    for seed in range(10):
        r = run_matrix_case(model, EXO, [], noise_deg=0.4, duration_s=2.0, seeds=(300 + 3 * seed, 301 + 3 * seed),
                            heldout_seed=302 + 3 * seed, noise_cutoff_hz=5.0, drift_deg=0.2)
        named.append(r["named"])
    assert sum(not n for n in named) >= 9, named


def test_repeated_trials_give_the_noise_size_of_any_colour_drift_included():
    """Two trials of one input (one seed, two noise seeds): 0.4 deg low-passed at 5 Hz plus 0.2 deg of slow
    drift, whose total SD (0.45 deg) their difference gives, where one trial's spectrum above 3 Hz sees
    neither the drift nor the noise's low band. Trials of other inputs are not repeats."""
    from fingerexo_cli.workflows.diagnose.synth import synthesize

    model = rig_model()
    kw = dict(duration_s=6.0, noise_deg=0.4, noise_cutoff_hz=5.0, drift_deg=0.2, settle_s=0.5, seed=11)
    a, b = (synthesize(model, EXO, noise_seed=k, **kw) for k in (1, 2))
    other = synthesize(model, EXO, **(kw | {"seed": 12}))
    joints = list(a.angle_rad)
    sd, pairs = N.from_repeats([a, b, other], joints)
    truth = np.sqrt(0.4**2 + 0.2**2)
    assert pairs == 1 and np.rad2deg(sd) == pytest.approx(truth, rel=0.15)
    assert N.from_repeats([a, other], joints) is None
    assert not np.allclose(a.angle_rad[joints[0]], b.angle_rad[joints[0]]), "the noise differs between repeats"


def test_slow_noise_on_clean_data_with_a_repeated_input_gets_none_and_its_size_from_the_repeat():
    """AR(1) noise of rho 0.95 plus 0.2 deg of drift (0.45 deg in all), no hidden effect, on the default
    patient: with the two fitting trials repeating one input (each its own noise), the noise's size is read
    from their difference, within 25 % of the truth, and nothing is named, verdict ``none``; from one trial
    per input the same noise reads as a gap above the floor (the spectrum sees only its band above 3 Hz)."""
    import mujoco

    from tests.conftest import MODELS

    model = mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))
    noise = dict(noise_deg=0.4, noise_ar1_rho=0.95, drift_deg=0.2, duration_s=6.0)
    truth = np.sqrt(0.4**2 + 0.2**2)
    for seed in range(2):
        r = run_matrix_case(model, EXO, [], seeds=(700 + 3 * seed,) * 2, heldout_seed=702 + 3 * seed,
                            noise_seeds=(900 + 2 * seed, 901 + 2 * seed), **noise)
        assert r["noise"]["source"] == "repeats" and r["noise"]["repeated_pairs"] == 1
        assert np.rad2deg(r["noise"]["sd_rad"]) == pytest.approx(truth, rel=0.25)
        assert not r["named"] and r["verdict"] == "none", r["verdict"]
    one_per_input = run_matrix_case(model, EXO, [], seeds=(700, 701), heldout_seed=702, **noise)
    assert one_per_input["noise"]["source"] == "spectrum"
    assert np.rad2deg(one_per_input["noise"]["sd_rad"]) < 0.75 * truth


def test_synthetic_ar1_noise_has_its_size_and_its_correlation():
    """The AR(1) noise a synthetic trial can carry (slow noise, ``synth``'s and the matrix's): the SD asked
    for and a lag-1 autocorrelation of rho."""
    rng = np.random.default_rng(4)
    x = N.colored(rng, 20000, SD, RATE_HZ, ar1_rho=0.95)
    assert np.std(x) == pytest.approx(SD, rel=1e-9)
    lag1 = float(np.corrcoef(x[1:], x[:-1])[0, 1])
    assert lag1 == pytest.approx(0.95, abs=0.01)
    white = N.colored(np.random.default_rng(4), 20000, SD, RATE_HZ)
    assert abs(float(np.corrcoef(white[1:], white[:-1])[0, 1])) < 0.03
