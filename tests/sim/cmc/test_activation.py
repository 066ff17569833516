"""Activation dynamics over a control interval: the compiled recursion is NumPy's to the last bit, the
activations it predicts are MuJoCo's, and the excitation it inverts reaches its target."""

import mujoco
import numpy as np
import pytest

from fingerexo_cli.sim.cmc.activation import ActivationDynamics
from tests.conftest import MODELS


def numpy_reference(dyn, a0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The recursion by NumPy's array operations (the package's implementation before it was compiled)."""
    u_free = u                                  # an actuator without a state: its control, any range
    u = np.minimum(np.maximum(u, 0.0), 1.0)
    a = np.empty(u.shape)
    a[...] = a0
    # With u constant the activation moves monotonically towards it and never crosses it (the
    # Euler factor is in [0, 1]), so whether it rises or falls is settled at the start.
    rising = u > a
    k_rise = np.where(rising, dyn._dt_rise, 0.0)
    k_fall = np.where(rising, 0.0, dyn._dt_fall)
    # inside [0, 1] (and rates below 1) the activation cannot leave [0, 1]: no clipping needed
    clip = not (dyn._rates_below_one and a.min() >= 0.0 and a.max() <= 1.0)
    d = a - u
    s, t = np.empty(u.shape), np.empty(u.shape)
    for steps in dyn._chunks:
        if clip:
            np.minimum(np.maximum(a, 0.0), 1.0, out=s)
            np.multiply(s, dyn._s1, out=s)
        else:
            np.multiply(a, dyn._s1, out=s)
        s += dyn._s0                                   # tau factor: 0.5 + 1.5 a, or 1
        np.divide(k_rise, s, out=t)
        s *= k_fall
        t += s                                          # rate: dt/tau_rise/s or dt/tau_fall*s
        np.subtract(1.0, t, out=t)
        if clip:
            np.maximum(t, 0.0, out=t)
        d *= t**steps
        np.add(u, d, out=a)
        np.subtract(a, u, out=d)
    return np.where(dyn.has_state, a, u_free)


def numpy_excitation(dyn, a0, a_target, u_lo, u_hi):
    """The excitation by NumPy's array operations (the package's implementation before it was compiled)."""
    a_mid = np.minimum(np.maximum(0.5 * (a0 + a_target), 0.0), 1.0)
    scale = dyn._s0 + dyn._s1 * a_mid
    rate = np.where(a_target > a0, dyn._dt_rise / scale, dyn._dt_fall * scale)
    gain = 1.0 - np.maximum(1.0 - rate, 0.0) ** dyn.n_steps
    gain = np.maximum(gain, 1e-12)
    u0 = (a_target - a0 * (1.0 - gain)) / gain
    probe = np.empty((2, len(u0)))
    probe[0] = u0
    np.add(u0, 1e-3, out=probe[1])
    reached = numpy_reference(dyn, a0, probe)
    slope = np.maximum((reached[1] - reached[0]) / 1e-3, 1e-6)
    u = u0 + (a_target - reached[0]) / slope
    u = np.minimum(np.maximum(u, u_lo), u_hi)
    return np.where(dyn.has_state, u, np.minimum(np.maximum(a_target, u_lo), u_hi))


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))


@pytest.mark.parametrize("interval_s", [0.01, 0.005, 0.003])
def test_the_compiled_recursion_is_numpys_to_the_last_bit(model, interval_s):
    """The activation reached and the excitation inverted. Rising and falling, inside and outside [0, 1] (clipping on), activations at and off the bounds, an
    odd number of steps (a last chunk of one): every element identical."""
    dyn = ActivationDynamics(model, np.arange(model.nu), interval_s)
    rng = np.random.default_rng(3)
    for a0 in (rng.uniform(0.0, 1.0, model.nu), np.zeros(model.nu), np.ones(model.nu),
               rng.uniform(-0.2, 1.2, model.nu)):
        u = rng.uniform(-0.3, 1.3, (5, model.nu))
        u[0] = a0                               # held exactly where it is
        got, want = dyn.final_activation(a0, u), numpy_reference(dyn, a0, u)
        assert got.shape == want.shape and np.array_equal(got, want), np.max(np.abs(got - want))
        assert np.array_equal(dyn.final_activation(a0, u[1]), numpy_reference(dyn, a0, u[1]))
        for target in (rng.uniform(0.0, 1.0, model.nu), a0, rng.uniform(-0.1, 1.1, model.nu)):
            lo, hi = rng.uniform(0.0, 0.2, model.nu), rng.uniform(0.6, 1.0, model.nu)
            got, want = dyn.excitation(a0, target, lo, hi), numpy_excitation(dyn, a0, target, lo, hi)
            assert np.array_equal(got, want), np.max(np.abs(got - want))


def test_the_predicted_activation_is_mujocos_within_the_chunks_tau(model):
    """The recursion against MuJoCo's own activation dynamics over the interval: 10 steps of 1 ms, tau held
    for 2 of them, so within a fraction of a percent of the activation's change."""
    dyn = ActivationDynamics(model, np.arange(model.nu), 0.01)
    data = mujoco.MjData(model)
    data.act[:] = 0.3
    u = np.array([1.0, 0.0, 0.6, 0.1, 0.9, 0.3, 0.0])
    predicted = dyn.final_activation(dyn.current(data), u)
    data.ctrl[:] = u
    for _ in range(10):
        mujoco.mj_step(model, data)
    moved = np.abs(data.act - 0.3)
    assert np.all(np.abs(predicted - data.act) <= 0.02 * np.maximum(moved, 1e-3))


def test_activation_inversion_reaches_target_activation():
    model = mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))
    ids = np.arange(model.nu)
    dyn = ActivationDynamics(model, ids, 0.01)
    data = mujoco.MjData(model)
    data.act[:] = 0.2
    lo, hi = dyn.reachable(np.full(model.nu, 0.2), np.zeros(model.nu), np.ones(model.nu))
    assert np.all(lo < 0.2) and np.all(hi > 0.2) and np.all(hi < 1.0)
    share = np.array([0.9, -0.8, 0.0, 0.5, -0.3, 0.7, -0.95])
    target = np.where(share > 0, 0.2 + share * (hi - 0.2), 0.2 - share * (lo - 0.2))
    u = dyn.excitation(dyn.current(data), target, np.zeros(model.nu), np.ones(model.nu))
    data.ctrl[:] = u
    for _ in range(10):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.act, target, atol=0.01)   # <= 2 % of the largest change
