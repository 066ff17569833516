"""The OSQP static optimisation against closed-form answers."""

import numpy as np

from fingerexo_cli.cmc.qp import TrackingQP


def test_fast_target_is_the_least_norm_solution_when_bounds_are_inactive():
    rng = np.random.default_rng(3)
    n_x, n_t = 8, 3
    gain = rng.normal(size=(n_t, n_x)) * np.array([1e4, 1e3, 1e5])[:, None]   # finger-like row scales
    rhs = rng.normal(size=n_t)
    qp = TrackingQP(n_x, n_t, fast=True)
    result = qp.solve(gain, rhs, -np.ones(n_x) * 10, np.ones(n_x) * 10, np.ones(n_t), np.ones(n_x))
    expected = np.linalg.pinv(gain) @ rhs
    assert result.ok
    np.testing.assert_allclose(result.x, expected, rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(gain @ result.x, rhs, rtol=1e-5, atol=1e-9)


def test_slow_target_matches_regularised_least_squares():
    rng = np.random.default_rng(4)
    n_x, n_t = 6, 2
    gain = rng.normal(size=(n_t, n_x))
    rhs = rng.normal(size=n_t)
    weights = np.array([3.0, 0.5])
    qp = TrackingQP(n_x, n_t, fast=False)
    result = qp.solve(gain, rhs, -np.ones(n_x) * 10, np.ones(n_x) * 10, weights, np.ones(n_x))
    # min |x|^2 + sum w (rhs - G x)^2  ->  (I + G^T W G) x = G^T W rhs
    expected = np.linalg.solve(np.eye(n_x) + gain.T @ np.diag(weights) @ gain, gain.T @ (weights * rhs))
    np.testing.assert_allclose(result.x, expected, rtol=1e-4, atol=1e-7)


def test_bounds_are_respected_and_reused_setup_warm_starts():
    qp = TrackingQP(3, 1, fast=True)
    gain = np.array([[1.0, 1.0, 1.0]])
    lo, hi = np.zeros(3), np.array([0.2, 1.0, 1.0])
    for target in (0.9, 1.5, 0.3):
        result = qp.solve(gain, np.array([target]), lo, hi, np.ones(1), np.ones(3))
        assert result.ok
        assert np.all(result.x >= lo - 1e-6) and np.all(result.x <= hi + 1e-6)
        assert gain @ result.x == np.array([target]).round(6) or abs(gain @ result.x - target) < 1e-5
