"""A synthetic trial that starts at rest (``synthesize(settle_s=...)``) against the default start from the
straight finger, on the calibrated default model with a hidden capstan friction (the case of the
identification matrix whose default-start trials bias the fit)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.evaluate import residuals_and_rms
from fingerexo_cli.workflows.diagnose.run import exotendons_of
from fingerexo_cli.workflows.diagnose.synth import synthesize
from tests.conftest import MODELS

CAPSTAN = [EffectInstance("tendon_friction_capstan", "TFP", {"mu_wrap": 0.6})]


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))


def test_a_settled_trial_starts_at_rest_and_the_default_one_drops(model):
    exo = exotendons_of(model)
    dropped = synthesize(model, exo, 1.0, seed=11, effects=CAPSTAN)
    settled = synthesize(model, exo, 1.0, seed=11, effects=CAPSTAN, settle_s=2.0)
    motion = {name: max(np.ptp(np.rad2deg(q[:10])) for q in t.angle_rad.values())
              for name, t in (("dropped", dropped), ("settled", settled))}
    assert motion["dropped"] > 30.0          # from the straight finger into flexion within 0.1 s
    assert motion["settled"] < 1.0
    np.testing.assert_array_equal(settled.time_s, dropped.time_s)
    for e in exo:                             # the same recorded inputs
        np.testing.assert_array_equal(settled.tension_N[e], dropped.tension_N[e])


def test_replayed_from_its_noisy_first_sample_a_trial_is_reproduced_to_the_noise(model):
    """Seed 11's first PIP sample is 0.56 deg off (2.8 SD of the 0.2 deg noise), past PIP's extension stop.
    Replayed from it with the true effect, both the settled and the dropping trial are reproduced to the
    noise on every channel: the stiff range stop puts the start back inside the range at once. (With
    MuJoCo's soft default stop the dropping trial stayed 0.56 deg off at MCP: the friction kept the
    start's error; measured seeds 11-13 now: 0.19-0.22 deg on every channel, both starts.)"""
    exo = exotendons_of(model)
    outputs = ["mcp", "pip", "dip"]
    noise_rad = np.deg2rad(0.2)
    dropped = synthesize(model, exo, 10.0, seed=11, effects=CAPSTAN, noise_deg=0.2)
    settled = synthesize(model, exo, 10.0, seed=11, effects=CAPSTAN, noise_deg=0.2, settle_s=2.0)
    assert np.rad2deg(dropped.angle_rad["pip"][0]) < -0.5          # the noisy start, past the stop
    _, rms_dropped = residuals_and_rms(model, exo, CAPSTAN, [dropped], outputs)
    _, rms_settled = residuals_and_rms(model, exo, CAPSTAN, [settled], outputs)
    assert max(rms_dropped.values()) < 1.1 * noise_rad
    assert max(rms_settled.values()) < 1.1 * noise_rad
