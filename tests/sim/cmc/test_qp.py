"""The static optimisation (DAQP, OSQP, qpsolvers) against closed-form answers and each other."""

import numpy as np
import pytest

from fingerexo_cli.sim.cmc import qp as qp_module
from fingerexo_cli.sim.cmc.qp import DaqpQP, TrackingQP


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


# --- certified active-set step against OSQP ---------------------------------------------------------
# Sequences of QPs with the CMC's structure, drifting from step to step as in a trial so that the
# active set mostly carries over and sometimes changes: 7 activations (cost 1) and 3 reserve torques
# (cost 1e6); three finger rows weighted 1000 and three exoskeleton rows weighted 0.1. "cmc": finger-like
# scales (1e3-3e5 rad/s^2 per unit activation) and exoskeleton rows that are exact combinations of the
# finger rows (the rocking links follow the finger), so that the tracking term is ~1e12 times stiffer
# than the activation cost. "plain": unit scales and independent rows, where a bounded least-squares
# solver gives an exact reference.

N_MUS, N_RES, N_FIN = 7, 3, 3


def _structured_sequence(seed: int, kind: str = "cmc", n_steps: int = 120):
    rng = np.random.default_rng(seed)
    n_x = N_MUS + N_RES
    row_scale = np.array([1e4, 1e5, 3e5]) if kind == "cmc" else np.ones(N_FIN)
    g_fin = rng.normal(size=(N_FIN, n_x)) * row_scale[:, None]
    g_fin[:, N_MUS:] *= 0.1
    g_exo = rng.normal(size=(N_FIN, N_FIN)) * 0.2 @ g_fin if kind == "cmc" else rng.normal(size=(N_FIN, n_x))
    weights = np.r_[np.full(N_FIN, 1000.0), np.full(N_FIN, 0.1)] if kind == "cmc" else np.r_[np.full(N_FIN, 5.0), np.ones(N_FIN)]
    cost = np.r_[np.ones(N_MUS), np.full(N_RES, 1e6 if kind == "cmc" else 4.0)]
    phase = rng.uniform(0, 2 * np.pi, n_x)
    steps = []
    for k in range(n_steps):
        t = k / n_steps
        drift = 1.0 + 0.05 * np.sin(2 * np.pi * t + phase)
        gain = np.vstack([g_fin, g_exo]) * drift
        # a target the muscles can mostly reach: activations swinging through their lower bounds
        x_true = np.r_[0.08 + 0.1 * np.sin(4 * np.pi * t + phase[:N_MUS]), np.zeros(N_RES)]
        lo = np.r_[0.01 + 0.01 * np.sin(3 * np.pi * t + phase[:N_MUS]), np.full(N_RES, -1.0)]
        hi = np.r_[np.full(N_MUS, 0.55), np.full(N_RES, 1.0)]
        rhs = gain @ np.clip(x_true, lo, hi) + np.r_[np.zeros(N_FIN), row_scale * 1e-3 * np.cos(2 * np.pi * t + phase[:N_FIN])]
        steps.append((gain, rhs, lo, hi, weights, cost))
    return steps


def _bvls(gain, rhs, lo, hi, weights, cost):
    """Bounded least squares in sqrt-weighted, column-scaled form (fixed variables moved to the
    right-hand side): the exact reference where the problem is well scaled."""
    from scipy.optimize import lsq_linear

    x = lo.copy()
    free = hi > lo
    col = 1.0 / np.sqrt(cost[free])
    a = np.vstack([np.sqrt(weights)[:, None] * gain[:, free] * col, np.eye(free.sum())])
    b = np.r_[np.sqrt(weights) * (rhs - gain[:, ~free] @ lo[~free]), np.zeros(free.sum())]
    x[free] = lsq_linear(a, b, bounds=(lo[free] / col, hi[free] / col), method="bvls", tol=1e-15).x * col
    return x


def _objective(x, gain, rhs, lo, hi, weights, cost):
    return np.sum(cost * x**2) + np.sum(weights * (rhs - gain @ x) ** 2)


def _active_pattern(x, lo, hi):
    return tuple(np.r_[x <= lo + 1e-9, x >= hi - 1e-9])


def _run_pair(steps, reference_settings=None, **kwargs):
    """The same sequence through the default DAQP path and through OSQP alone (optionally with other
    OSQP settings); returns the DAQP solver and the (DAQP, OSQP) result pairs."""
    fast = DaqpQP(10, 6, **kwargs)
    saved = qp_module.OSQP_SETTINGS
    qp_module.OSQP_SETTINGS = reference_settings or saved
    try:
        osqp_only = TrackingQP(10, 6, **kwargs)
    finally:
        qp_module.OSQP_SETTINGS = saved
    pairs = []
    for args in steps:
        a, b = fast.solve(*args), osqp_only.solve(*args)
        assert a.ok and b.ok
        assert np.all(a.x >= args[2]) and np.all(a.x <= args[3])
        np.testing.assert_allclose(a.error, args[1] - args[0] @ a.x)
        pairs.append((a, b))
    assert osqp_only.stats == {"daqp": 0, "osqp": len(steps)}
    return fast, pairs


# At the CMC's scales OSQP at the CMC's tolerances (1e-7) is accurate to only ~1e-2 in activation
# on these sequences (the cost is flat along the co-contraction directions); OSQP run to 1e-12 and
# polished is the reference there.
TIGHT = dict(qp_module.OSQP_SETTINGS, eps_abs=1e-12, eps_rel=1e-12, max_iter=40000, polish_refine_iter=10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_daqp_is_the_exact_optimum_on_well_scaled_qps(seed):
    steps = _structured_sequence(seed, "plain")
    fast, pairs = _run_pair(steps)
    patterns = set()
    for args, (a, b) in zip(steps, pairs):
        exact = _bvls(*args)
        np.testing.assert_allclose(a.x, exact, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.x, exact, rtol=0, atol=1e-5)
        patterns.add(_active_pattern(exact, args[2], args[3]))
    assert len(patterns) >= 4, "the sequence should change the active set"
    assert fast.stats == {"daqp": len(steps), "osqp": 0}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_daqp_matches_tight_osqp_on_cmc_like_qps(seed):
    steps = _structured_sequence(seed, "cmc")
    fast, pairs = _run_pair(steps, reference_settings=TIGHT)
    patterns = set()
    for args, (a, b) in zip(steps, pairs):
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-7)
        # (a change of 1e-9 in x moves this ill-conditioned cost by ~1e-7 of itself)
        assert _objective(a.x, *args) <= _objective(b.x, *args) * (1 + 1e-6)
        patterns.add(_active_pattern(b.x, args[2], args[3]))
    assert len(patterns) >= 4
    assert fast.stats == {"daqp": len(steps), "osqp": 0}


@pytest.mark.parametrize("kind", ["plain", "cmc"])
def test_daqp_with_the_fast_target(kind):
    """Equality ("fast") target on the finger rows, the exoskeleton rows soft."""
    steps = _structured_sequence(3, kind)
    hard = np.r_[np.ones(N_FIN, bool), np.zeros(N_FIN, bool)]
    fast, pairs = _run_pair(steps, reference_settings=TIGHT, fast=True, hard=hard)
    for args, (a, b) in zip(steps, pairs):
        row = np.abs(args[0][:N_FIN]).max(axis=1)
        np.testing.assert_allclose((args[1][:N_FIN] - args[0][:N_FIN] @ a.x) / row, 0.0, atol=1e-6)   # held rows
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-7)
        if kind == "plain":   # (at the CMC's scales rounding in the held rows moves the soft cost more)
            soft = (*args[:4], np.where(hard, 0.0, args[4]), args[5])     # the held rows are constraints
            assert _objective(a.x, *soft) <= _objective(b.x, *soft) * (1 + 1e-9)
    assert fast.stats == {"daqp": len(steps), "osqp": 0}


def test_a_wrong_warm_start_still_gives_the_optimum():
    """The previous interval's multipliers are only a guess of the active set: those of a QP with
    another active set (or of no QP) lead to the same exact optimum."""
    steps = _structured_sequence(0, "plain")
    args = steps[87]
    exact = _bvls(*args)
    assert (exact[:N_MUS] > args[2][:N_MUS] + 1e-6).sum() >= 2 and (exact <= args[2] + 1e-9).sum() >= 2
    for guess in (steps[0], steps[40], None):
        qp = DaqpQP(10, 6)
        if guess is not None:
            qp.solve(*guess)
        np.testing.assert_allclose(qp.solve(*args).x, exact, rtol=0, atol=1e-9)
        assert qp.stats["osqp"] == 0


class _IterationLimited:
    """The real DAQP whose workspaces stop after one iteration, without an optimum (exit flag -4)."""

    def __init__(self, daqp):
        self._daqp, self.flags = daqp, []

    def Model(self):
        outer = self

        class Limited:
            def __init__(self):
                self._model = outer._daqp.Model()

            def setup(self, *args):
                return self._model.setup(*args)

            @property
            def settings(self):
                return self._model.settings

            @settings.setter
            def settings(self, value):
                self._model.settings = dict(value, iter_limit=1)

            def solve(self):
                result = self._model.solve()
                outer.flags.append(result[2])
                return result
        return Limited()


def test_a_step_daqp_does_not_solve_goes_to_osqp():
    args = _structured_sequence(0, "plain")[87]
    qp = DaqpQP(10, 6)
    qp._daqp = limited = _IterationLimited(qp._daqp)
    result = qp.solve(*args)
    assert limited.flags == [-4] and qp.stats == {"daqp": 0, "osqp": 1}
    assert result.ok and result.status == "solved"
    np.testing.assert_allclose(result.x, _bvls(*args), rtol=0, atol=1e-5)


def test_fixed_variables_are_held():
    """A variable with lo == hi (a device's exotendon) is held exactly; the rest is the optimum."""
    gain, rhs, lo, hi, weights, cost = _structured_sequence(1, "plain")[5]
    lo, hi = lo.copy(), hi.copy()
    lo[4] = hi[4] = 0.2
    qp = DaqpQP(10, 6)
    for _ in range(2):
        result = qp.solve(gain, rhs, lo, hi, weights, cost)
    assert qp.stats == {"daqp": 2, "osqp": 0} and result.x[4] == 0.2
    np.testing.assert_allclose(result.x, _bvls(gain, rhs, lo, hi, weights, cost), rtol=0, atol=1e-9)


def test_a_row_of_weight_zero_constrains_nothing():
    gain, rhs, lo, hi, weights, cost = _structured_sequence(2, "plain")[10]
    weights = weights.copy()
    weights[4] = 0.0
    result = DaqpQP(10, 6).solve(gain, rhs, lo, hi, weights, cost)
    np.testing.assert_allclose(result.x, _bvls(gain, rhs, lo, hi, weights, cost), rtol=0, atol=1e-9)


class _InterruptedOnce:
    """OSQP's own reply when a Ctrl-C lands inside its solve (status OSQP_SIGINT), then the real solver."""

    def __init__(self, solver):
        self._solver, self.calls = solver, 0

    def __getattr__(self, name):
        return getattr(self._solver, name)

    def solve(self, **kw):
        self.calls += 1
        if self.calls == 1:
            class Info:
                status_val, status = qp_module.OSQP_SIGINT, "interrupted"
            return type("Result", (), {"info": Info, "x": None})()
        return self._solver.solve(**kw)


def _interrupted_qp():
    qp = TrackingQP(3, 1, fast=True)
    qp._solver = _InterruptedOnce(qp._solver)
    return qp, (np.array([[1.0, 1.0, 1.0]]), np.array([0.9]), np.zeros(3), np.ones(3), np.ones(1), np.ones(3))


def test_a_ctrl_c_that_osqp_caught_is_raised_as_keyboard_interrupt():
    import signal
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        qp, args = _interrupted_qp()
        with pytest.raises(KeyboardInterrupt):
            qp.solve(*args)
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("handler", ["ignored", "clean stop"])
def test_a_ctrl_c_that_osqp_caught_goes_to_the_process_handler_and_the_qp_is_solved(handler):
    import signal
    asked = []
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN if handler == "ignored" else
                             (lambda signum, frame: asked.append(signum)))
    try:
        qp, args = _interrupted_qp()
        result = qp.solve(*args)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert result.ok and np.isclose(result.x.sum(), 0.9, atol=1e-6)
    assert asked == ([] if handler == "ignored" else [signal.SIGINT])


def test_cmc_solver_runs_any_installed_qpsolvers_solver_to_the_same_trial():
    """cmc.solver names a qpsolvers solver (Clarabel, an interior-point solver, here): the finger's trial
    tracks as with the default path, to within the QP tolerances."""
    pytest.importorskip("clarabel", reason="the test extra installs Clarabel (pip install 'fingerexo[test]')")
    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.sim.trial import run_trial
    from tests.conftest import CONFIGS

    runs = {solver: run_trial(load_trial(CONFIGS / "healthy.yaml", ["trajectory.duration_s=1", f"cmc.solver={solver}"]),
                              want_series=False).metrics for solver in ("daqp", "clarabel")}
    assert runs["clarabel"]["status"] == "ok", runs["clarabel"]["reason"]
    for joint in ("mcp", "pip", "dip"):
        assert runs["clarabel"][f"rms_deg_{joint}"] == pytest.approx(runs["daqp"][f"rms_deg_{joint}"], abs=0.05)
    assert runs["clarabel"]["mean_muscle_force_N"] == pytest.approx(runs["daqp"]["mean_muscle_force_N"], rel=0.01)


def test_the_qpsolvers_path_solves_eq3_in_its_scaled_variables():
    """QpsolversQP against the closed form of the slow target (as the OSQP test above)."""
    pytest.importorskip("clarabel", reason="the test extra installs Clarabel (pip install 'fingerexo[test]')")
    from fingerexo_cli.sim.cmc.qp import make_qp

    rng = np.random.default_rng(4)
    n_x, n_t = 6, 2
    gain = rng.normal(size=(n_t, n_x)) * np.array([1e5, 1e3])[:, None]
    rhs = rng.normal(size=n_t)
    weights, cost = np.array([3.0, 0.5]), np.linspace(1.0, 2.0, n_x)
    result = make_qp("clarabel", n_x, n_t).solve(gain, rhs, -np.ones(n_x) * 10, np.ones(n_x) * 10, weights, cost)
    expected = np.linalg.solve(np.diag(cost) + gain.T @ np.diag(weights) @ gain, gain.T @ (weights * rhs))
    assert result.ok
    np.testing.assert_allclose(result.x, expected, rtol=1e-5, atol=1e-9)


def test_bounds_crossed_by_rounding_pin_the_variable_at_its_lower_bound():
    """x_hi a hair below x_lo (a device's pinned activation after rounding) is lo == hi at x_lo, not an
    infeasible QP (DAQP's setup refuses crossed bounds)."""
    gain, rhs, lo, hi, weights, cost = _structured_sequence(1, "plain")[5]
    lo, hi = lo.copy(), hi.copy()
    lo[4], hi[4] = 0.2, 0.2 - 1e-12
    result = DaqpQP(10, 6).solve(gain, rhs, lo, hi, weights, cost)
    assert result.ok and result.x[4] == 0.2
    hi[4] = 0.2
    np.testing.assert_allclose(result.x, _bvls(gain, rhs, lo, hi, weights, cost), rtol=0, atol=1e-9)


def test_a_qp_with_non_finite_gains_is_not_solved():
    gain, rhs, lo, hi, weights, cost = _structured_sequence(1, "plain")[5]
    gain = gain.copy()
    gain[0, 0] = np.nan
    result = DaqpQP(10, 6).solve(gain, rhs, lo, hi, weights, cost)
    assert not result.ok and np.isnan(result.x).all()


def test_the_qpsolvers_path_holds_pinned_variables_and_the_fast_targets_rows():
    """A pinned variable (lo == hi: a device's exotendon) and the fast target's held rows are boxes of
    zero width, which Clarabel refuses: they are substituted out, and the answer is DAQP's."""
    pytest.importorskip("clarabel", reason="the test extra installs Clarabel (pip install 'fingerexo[test]')")
    from fingerexo_cli.sim.cmc.qp import make_qp

    gain, rhs, lo, hi, weights, cost = _structured_sequence(1, "plain")[5]
    lo, hi = lo.copy(), hi.copy()
    lo[4] = hi[4] = 0.2
    hard = np.r_[np.ones(N_FIN, bool), np.zeros(N_FIN, bool)]
    for fast in (False, True):
        want = DaqpQP(10, 6, fast=fast, hard=hard).solve(gain, rhs, lo, hi, weights, cost)
        got = make_qp("clarabel", 10, 6, fast=fast, hard=hard).solve(gain, rhs, lo, hi, weights, cost)
        assert got.ok and got.x[4] == pytest.approx(0.2, abs=1e-12)
        np.testing.assert_allclose(got.x, want.x, rtol=0, atol=1e-6)
