"""Muscle model unit tests on the compiled actuators of models/finger_exo.xml (MuJoCo's own curves)."""

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model import anatomy as A
from tests.conftest import MODELS


DESIGN = A.design_for(A.DEFAULT_TOPOLOGY)      # the [CAL] values finger_exo.xml was generated with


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
    expected = spec.f0_hz_n * DESIGN.muscle_f0_scale * np.cos(np.deg2rad(spec.pennation_deg))
    assert _gain(model, i, 1.0) == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("spec", A.MUSCLES, ids=lambda s: s.name)
def test_hill_mapping_optimal_length_and_slack(model, spec):
    """L0 = l_opt cos(alpha) and the slack length lies between MoBL's and Holzbaur's as the design says."""
    i = model.actuator(spec.name).id
    prm = model.actuator_gainprm[i]
    lr = model.actuator_lengthrange[i]
    l0 = (lr[1] - lr[0]) / (prm[1] - prm[0])
    assert l0 == pytest.approx(spec.l_opt_m * np.cos(np.deg2rad(spec.pennation_deg)), rel=1e-5)
    expected = spec.l_slack_mobl_m + DESIGN.tendon_slack_blend * (spec.l_slack_hz_m - spec.l_slack_mobl_m)
    assert lr[0] - prm[0] * l0 == pytest.approx(expected, abs=1e-5)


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


def test_exotendons_are_musculotendon_units_as_designed(model):
    """Normalised length over the finger's ROM centred on the design's range centre, width 0.5; passive
    (pretension) force only where the design gives exotendon_fpmax > 0, rising with stretch."""
    for name in ("TFD", "TFP", "TE"):
        i = model.actuator(name).id
        r0, r1 = model.actuator_gainprm[i, :2]
        assert (r0 + r1) / 2 == pytest.approx(DESIGN.exotendon_range_centre) and r1 - r0 == pytest.approx(0.5)
        assert model.actuator_gainprm[i, 2] == pytest.approx(DESIGN.exotendon_f0_N)
        if DESIGN.exotendon_fpmax > 0:
            assert model.actuator_biastype[i] == int(mujoco.mjtBias.mjBIAS_MUSCLE)
            stretch = [_bias(model, i, x) for x in (1.0, 1.1, 1.3)]
            assert stretch[0] == pytest.approx(0.0, abs=1e-9) and 0 < stretch[1] < stretch[2]
        else:
            assert model.actuator_biastype[i] == int(mujoco.mjtBias.mjBIAS_NONE)
