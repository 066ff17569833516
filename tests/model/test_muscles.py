"""Muscle model unit tests on the compiled actuators of models/finger_exo.xml (MuJoCo's own curves)."""

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model import anatomy as A
from tests.conftest import MODELS


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))


def _gain(model, i, norm_length, norm_velocity=0.0):
    prm = model.actuator_gainprm[i, :9].copy()
    lr = model.actuator_lengthrange[i]
    l0 = (lr[1] - lr[0]) / (prm[1] - prm[0])
    length = lr[0] + (norm_length - prm[0]) * l0
    velocity = norm_velocity * l0 * prm[6]
    return -mujoco.mju_muscleGain(length, velocity, lr, model.actuator_acc0[i], prm)


def _bias(model, i, norm_length):
    prm = model.actuator_biasprm[i, :9].copy()
    lr = model.actuator_lengthrange[i]
    l0 = (lr[1] - lr[0]) / (prm[1] - prm[0])
    length = lr[0] + (norm_length - prm[0]) * l0
    return -mujoco.mju_muscleBias(length, lr, model.actuator_acc0[i], prm)


@pytest.mark.parametrize("spec", A.MUSCLES, ids=lambda s: s.name)
def test_isometric_force_at_optimal_length_is_f0_cos_pennation(model, spec):
    i = model.actuator(spec.name).id
    expected = spec.f0_hz_n * np.cos(np.deg2rad(spec.pennation_deg))
    assert _gain(model, i, 1.0) == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("spec", A.MUSCLES, ids=lambda s: s.name)
def test_hill_mapping_optimal_length_and_slack(model, spec):
    """L0 = l_opt cos(alpha) and the slack length is MoBL's (models/README.md)."""
    i = model.actuator(spec.name).id
    prm = model.actuator_gainprm[i]
    lr = model.actuator_lengthrange[i]
    l0 = (lr[1] - lr[0]) / (prm[1] - prm[0])
    assert l0 == pytest.approx(spec.l_opt_m * np.cos(np.deg2rad(spec.pennation_deg)), rel=1e-5)
    assert lr[0] - prm[0] * l0 == pytest.approx(spec.l_slack_mobl_m, abs=1e-5)


@pytest.mark.parametrize("name", [m.name for m in A.MUSCLES])
def test_passive_force_zero_below_onset_and_rising_above(model, name):
    i = model.actuator(name).id
    below = [_bias(model, i, x) for x in (0.6, 0.8, 1.0)]
    above = [_bias(model, i, x) for x in (1.05, 1.15, 1.25, 1.35, 1.5)]
    assert below == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert all(b > a for a, b in zip(above, above[1:])) and above[0] > 0


@pytest.mark.parametrize("name", [m.name for m in A.MUSCLES])
def test_force_velocity_shape(model, name):
    i = model.actuator(name).id
    iso = _gain(model, i, 1.0, 0.0)
    shortening = [_gain(model, i, 1.0, v) for v in (-0.1, -0.5, -0.9)]
    lengthening = [_gain(model, i, 1.0, v) for v in (0.1, 0.5)]
    assert all(s < iso for s in shortening) and all(b < a for a, b in zip(shortening, shortening[1:]))
    assert _gain(model, i, 1.0, -1.0) == pytest.approx(0.0, abs=1e-9)      # zero at v = -vmax
    assert all(l > iso for l in lengthening)
    assert _gain(model, i, 1.0, 5.0) == pytest.approx(A.MUSCLE_FVMAX * iso, rel=1e-9)


def test_exotendons_have_no_passive_force_and_wide_force_range(model):
    for name in ("TFD", "TFP", "TE"):
        i = model.actuator(name).id
        assert model.actuator_biastype[i] == int(mujoco.mjtBias.mjBIAS_NONE)
        r0, r1 = model.actuator_gainprm[i, :2]
        ends = [_gain(model, i, x) / _gain(model, i, 1.0) for x in (r0, r1)]
        assert min(ends) > 0.6, "exotendon keeps >60 % of its force over the excursion of the finger's range"
