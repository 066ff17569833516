"""Static-optimisation QP of the CMC (Eq. 3), set up once in OSQP and updated each control interval.

Variables z = [x, e_hat]: x the actuator variables (muscle/exotendon activations, reserve controls),
e_hat_j = e_j / s_j the scaled acceleration error of tracked joint j, e = qdd* - qdd(x). Eq. (3) reads

    min  sum_i x_i^2 + sum_j w_j e_j^2
    s.t. (G x)_j + e_j = qdd*_j - qdd0_j,     x_min <= x <= x_max

with G the acceleration per unit x (rows: tracked joints). Each equality row is divided by
s_j = max_i |G_ji| so that its entries are at most 1 (the accelerations of a finger are ~1e6 rad/s^2
per unit activation); the cost of e_hat_j is then w_j s_j^2. The "fast" target fixes e = 0 on the
rows given as ``hard`` (the tracked finger joints; joints without an actuator of their own, such as
the exoskeleton's rocking links, stay soft, or the equality could not be met).
The sparsity pattern never changes: P is diagonal, A = [[I, 0], [G/s, I], [0, I]] with G dense.

Certified active-set step (``active_set=True``; the default is ``ACTIVE_SET``). From one control
interval to the next the QP barely changes and the set of activations at their bounds (antagonists at
zero excitation, say) is mostly the same. Each solve therefore first holds the variables that were at
a bound in the previous solution and solves the equality-constrained QP on the free ones exactly, a
dense KKT system of n_free + n_t rows in column-scaled variables x' = sqrt(2c) x (rows scaled by s):

    [ I      -G'^T ] [x'_F]   [ 0 ]        G' = (G_F / s) / sqrt(2 c_F),  r = (qdd* - qdd0 - G_B x_B) / s,
    [ G'      D    ] [ nu ] = [ r ]        D_j = 1 / (2 w_j s_j^2) (0 for the rows the fast target holds),

where nu_j = 2 w_j s_j^2 e_hat_j is the tracking row's multiplier. That saddle-point form is about as
well conditioned as G' itself, not the 1e12 of the cost (the normal equations would square it). The
result is used only if it is certified optimal for this step's QP, the KKT conditions to OSQP's own
tolerances: the free variables inside their bounds (BOUND_TOL), the rows met (e_hat = D nu, to
KKT_TOL: x is then the exact optimum of this QP with r moved by at most that), the gradient
2 c x - (G/s)^T nu zero on the free variables, >= 0 where a variable sits at its lower bound and <= 0
at its upper (to KKT_TOL relative to the cost gradient). Otherwise OSQP solves the step, warm-started
from the previous step's solution in its own primal and dual variables, and its active set is the
next step's guess. ``stats`` counts both paths. On the healthy trial's QPs 96 % of the steps take
the active-set step, which agrees with OSQP run to 1e-12 (and polished) to 2e-10 in activation;
OSQP at the CMC's 1e-7 is off by up to 5e-4 there (tests/cmc/test_qp.py has the same comparison on
random QPs of this structure).
No MuJoCo here.
"""

from __future__ import annotations

import signal
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.linalg.lapack import dgesv as _dgesv

from fingerexo_cli.errors import SpecError

OSQP_SETTINGS = dict(verbose=False, eps_abs=1e-7, eps_rel=1e-7, polishing=True, max_iter=20000, adaptive_rho_interval=25,
                     warm_starting=True, adaptive_rho=True, check_termination=10)
SOLVED = {"solved", "solved inaccurate"}
OSQP_SIGINT = int(osqp.SolverStatus.OSQP_SIGINT)
# ADMM that runs out of iterations has a usable point when the constraints are met: with the slow
# target any activation inside its bounds is feasible (the tracking rows are soft, e absorbs the
# rest), so the iterate clipped to the bounds is used; with the fast target only if the primal
# residual (scaled row units) is below PRIMAL_FEASIBLE. Such steps are counted (``suboptimal``).
PRIMAL_FEASIBLE = 1e-6
# Certificate of the active-set step (see the module docstring): bounds met to BOUND_TOL (activation
# units; the point is then clipped), held rows and stationarity to KKT_TOL relative to the size of
# their terms (as OSQP's eps_rel), the multiplier signs of the variables held at a bound to KKT_TOL.
BOUND_TOL = 1e-9
KKT_TOL = 1e-7
# A variable of an OSQP solution within this share of its range of a bound is taken as at the bound.
ACTIVE_TOL = 1e-7
# Default of ``TrackingQP(active_set=None)``: the certified active-set step before OSQP (the benchmark
# turns it off to time OSQP alone in the same run).
ACTIVE_SET = True


@dataclass
class QPResult:
    x: np.ndarray
    error: np.ndarray     # acceleration error e per tracked joint, rad/s^2
    status: str
    ok: bool
    suboptimal: bool = False


class TrackingQP:
    def __init__(self, n_x: int, n_t: int, fast: bool = False, hard: np.ndarray | None = None,
                 active_set: bool | None = None):
        self.n_x, self.n_t, self.fast = n_x, n_t, fast
        hard = np.ones(n_t, dtype=bool) if hard is None else np.asarray(hard, dtype=bool)
        n = n_x + n_t
        p_pattern = sp.identity(n, format="csc")
        pattern = np.zeros((n_x + 2 * n_t, n))
        pattern[:n_x, :n_x] = np.eye(n_x)
        pattern[n_x:n_x + n_t, :n_x] = 1.0
        pattern[n_x:n_x + n_t, n_x:] = np.eye(n_t)
        pattern[n_x + n_t:, n_x:] = np.eye(n_t)
        a_matrix = sp.csc_matrix(pattern)
        a_matrix.sort_indices()
        self._a_rows, self._a_cols = self._csc_coordinates(a_matrix)
        self._a_dense = pattern.copy()
        self._p_diag = np.ones(n)
        self._lower = np.zeros(n_x + 2 * n_t)
        self._upper = np.zeros(n_x + 2 * n_t)
        e_bound = np.where(hard & fast, 0.0, np.inf)
        self._lower[n_x + n_t:] = -e_bound
        self._upper[n_x + n_t:] = e_bound
        self._solver = osqp.OSQP()
        self._solver.setup(P=p_pattern, q=np.zeros(n), A=a_matrix, l=-np.ones(len(self._lower)),
                           u=np.ones(len(self._upper)), **OSQP_SETTINGS)
        self.active_set = ACTIVE_SET if active_set is None else bool(active_set)
        self._hard = hard & fast
        self._n_hard = int(np.count_nonzero(self._hard))
        self._at_lo: np.ndarray | None = None      # previous solution's active set
        self._at_hi: np.ndarray | None = None
        self._warm: tuple | None = None     # (x, e_hat, nu, grad, free) of a step OSQP did not see
        self.stats = {"active_set": 0, "osqp": 0}

    @staticmethod
    def _csc_coordinates(matrix: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
        cols = np.repeat(np.arange(matrix.shape[1]), np.diff(matrix.indptr))
        return matrix.indices.copy(), cols

    def solve(self, gain: np.ndarray, rhs: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray,
              weights: np.ndarray, cost: np.ndarray) -> QPResult:
        """``gain`` (n_t, n_x) = G; ``rhs`` = qdd* - qdd0; ``cost`` per x (1 in Eq. 3)."""
        n_x, n_t = self.n_x, self.n_t
        scale = np.maximum(np.abs(gain).max(axis=1), 1e-12)
        g_hat = gain / scale[:, None]
        r_hat = rhs / scale
        if self.active_set and self._at_lo is not None:
            x = self._active_set_step(g_hat, r_hat, scale, x_lo, x_hi, weights, cost)
            if x is not None:
                self.stats["active_set"] += 1
                return QPResult(x=x, error=rhs - gain @ x, status="solved (active set)", ok=True)
        self.stats["osqp"] += 1
        self._a_dense[n_x:n_x + n_t, :n_x] = g_hat
        self._p_diag[:n_x] = 2.0 * cost
        self._p_diag[n_x:] = 2.0 * weights * scale**2
        self._lower[:n_x] = x_lo
        self._upper[:n_x] = x_hi
        self._lower[n_x:n_x + n_t] = r_hat
        self._upper[n_x:n_x + n_t] = r_hat
        self._solver.update(Px=self._p_diag, Ax=self._a_dense[self._a_rows, self._a_cols],
                            l=self._lower, u=self._upper)
        if self._warm is not None:
            # OSQP's variables at the previous step's solution: z = [x, e_hat], P z + A^T y = 0
            x_prev, e_prev, nu, grad, free = self._warm
            self._solver.warm_start(x=np.concatenate([x_prev, e_prev]),
                                    y=np.concatenate([np.where(free, 0.0, -grad), -nu, np.where(self._hard, nu, 0.0)]))
            self._warm = None
        result = self._solver.solve(raise_error=False)
        if result.info.status_val == OSQP_SIGINT:
            result = self._after_ctrl_c()
        status = str(result.info.status)
        finite = result.x is not None and np.all(np.isfinite(result.x))
        suboptimal = finite and status == "maximum iterations reached" and (
            not self.fast or result.info.prim_res < PRIMAL_FEASIBLE)
        ok = finite and (status in SOLVED or suboptimal)
        if not ok:
            self._at_lo = self._at_hi = None
            return QPResult(x=np.full(n_x, np.nan), error=np.full(n_t, np.nan), status=status, ok=False)
        x = np.clip(result.x[:n_x], x_lo, x_hi)
        band = ACTIVE_TOL * np.maximum(x_hi - x_lo, 1.0)
        self._at_lo = x <= x_lo + band
        self._at_hi = (x >= x_hi - band) & ~self._at_lo
        error = rhs - gain @ x
        return QPResult(x=x, error=error, status=status, ok=True, suboptimal=suboptimal)

    def _after_ctrl_c(self):
        """OSQP catches a Ctrl-C that lands in its solve and returns 'interrupted': hand the signal to
        this process's own SIGINT handler (KeyboardInterrupt, a batch's clean stop, or ignored in a
        pool worker), then solve again if that handler lets the program go on."""
        handler = signal.getsignal(signal.SIGINT)
        if callable(handler):
            handler(signal.SIGINT, None)
        elif handler == signal.SIG_DFL:
            raise KeyboardInterrupt
        return self._solver.solve(raise_error=False)

    def _active_set_step(self, g_hat, r_hat, scale, x_lo, x_hi, weights, cost) -> np.ndarray | None:
        """The exact solution with the previous step's active set, or None where it is not certified
        optimal for this QP (module docstring)."""
        n_t = self.n_t
        fixed = x_hi <= x_lo
        movable = ~fixed
        at_lo = self._at_lo & movable
        at_hi = self._at_hi & movable
        held = fixed | at_lo | at_hi
        free = ~held
        f = free.nonzero()[0]
        n_f = f.size
        if n_f < self._n_hard:
            return None
        n = n_f + n_t
        x = np.where(at_hi, x_hi, x_lo)
        sq = np.sqrt(2.0 * cost[f])
        g_free = g_hat[:, f] / sq
        inv_w_s2 = 0.5 / (weights * scale**2)      # D; 0 on the held rows
        if self._n_hard:
            inv_w_s2[self._hard] = 0.0
        kkt = np.zeros((n, n))
        diagonal = np.ones(n)
        diagonal[n_f:] = inv_w_s2
        kkt.flat[::n + 1] = diagonal
        kkt[n_f:, :n_f] = g_free
        np.negative(g_free.T, out=kkt[:n_f, n_f:])
        b = np.zeros(n)
        np.subtract(r_hat, g_hat[:, held] @ x[held], out=b[n_f:])
        _, _, sol, info = _dgesv(kkt, b, overwrite_a=True, overwrite_b=True)
        if info != 0:
            return None
        x_free = sol[:n_f] / sq
        # Certificate. The rows are about rank-deficient (the exoskeleton's rocking follows the finger),
        # so most of nu lies where G^T does not see it, and e_hat = r_hat - G x is not accurate enough
        # to recompute it from (w s^2 ~ 1e14): the solve's nu is used; x is then the exact optimum of
        # this QP with r_hat moved by ``residual``, which must be within OSQP's primal tolerance.
        # Comparisons are written so that a NaN fails them.
        if not (((x_free - x_lo[f]) >= -BOUND_TOL).all() and ((x_hi[f] - x_free) >= -BOUND_TOL).all()):
            return None
        x[f] = x_free
        nu = sol[n_f:]
        e_hat = r_hat - g_hat @ x
        if not (np.abs(e_hat - nu * inv_w_s2) <= KKT_TOL * (1.0 + np.abs(r_hat))).all():
            return None
        cost_grad = 2.0 * cost * x
        grad = cost_grad - g_hat.T @ nu
        tol = KKT_TOL * (1.0 + np.abs(cost_grad).max())
        # free: |grad| <= tol; at the lower bound grad >= -tol, at the upper -grad >= -tol; fixed: none
        sign = at_lo.astype(float)
        sign -= at_hi
        if not ((grad * sign >= -tol).all() and (np.abs(grad[f]) <= tol).all()):
            return None
        np.minimum(np.maximum(x, x_lo, out=x), x_hi, out=x)
        self._warm = (x, e_hat, nu, grad, free)
        return x


BUILT_IN_SOLVERS = ("active_set", "osqp")


def installed_solvers() -> list[str]:
    """Names ``cmc.solver`` accepts: this module's two paths and every solver qpsolvers finds installed."""
    import qpsolvers  # lazy: qpsolvers imports every installed backend (~0.2 s); only cmc.solver needs it

    return [*BUILT_IN_SOLVERS, *sorted(s for s in qpsolvers.available_solvers if s not in BUILT_IN_SOLVERS)]


def make_qp(solver: str, n_x: int, n_t: int, fast: bool = False, hard: np.ndarray | None = None):
    """The QP of ``cmc.solver``: ``active_set`` (the certified active-set step, OSQP where it is not
    certified; the default), ``osqp`` (OSQP every step), or any other solver qpsolvers has installed
    (:class:`QpsolversQP`)."""
    if solver in BUILT_IN_SOLVERS:
        return TrackingQP(n_x, n_t, fast=fast, hard=hard, active_set=solver == "active_set")
    return QpsolversQP(n_x, n_t, solver, fast=fast, hard=hard)


class QpsolversQP:
    """Eq. (3) through ``qpsolvers.solve_problem`` with a named solver (DAQP, ProxQP, Clarabel, ...),
    dense, warm-started from the previous step's solution where the solver takes initial values. The
    variables are scaled so that the cost is the identity (as the active-set step's saddle-point form;
    the plain form has a cost condition number of ~1e15 on the finger, which dual solvers cannot take):
    x' = sqrt(2 c) x, e' = sqrt(2 w) e (e the acceleration error, rad/s^2), row j divided by s_j:

        min  1/2 |z|^2,   z = [x', e'];   (G/s) diag(1/sqrt(2c)) x' + diag(1/(sqrt(2w) s)) e' = r/s;
        sqrt(2c) x_min <= x' <= sqrt(2c) x_max,   e' = 0 on the hard rows of the fast target.

    A row whose weight is 0 constrains nothing and is left out (its e' fixed at 0)."""

    def __init__(self, n_x: int, n_t: int, solver: str, fast: bool = False, hard: np.ndarray | None = None):
        import qpsolvers  # lazy: qpsolvers imports every installed backend (~0.2 s); only cmc.solver needs it

        if solver not in qpsolvers.available_solvers:
            raise SpecError(f"field 'cmc.solver': {solver!r} is not an installed QP solver; installed: "
                            f"{', '.join(installed_solvers())}")
        self._qpsolvers = qpsolvers
        self.n_x, self.n_t, self.fast, self.solver = n_x, n_t, fast, solver
        self._hard = (np.ones(n_t, dtype=bool) if hard is None else np.asarray(hard, dtype=bool)) & fast
        n = n_x + n_t
        self._p = np.eye(n)
        self._q = np.zeros(n)
        self._a = np.zeros((n_t, n))
        self._lb = np.zeros(n)
        self._ub = np.zeros(n)
        self._previous: np.ndarray | None = None
        self.stats = {"active_set": 0, "osqp": 0, solver: 0}

    def solve(self, gain: np.ndarray, rhs: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray,
              weights: np.ndarray, cost: np.ndarray) -> QPResult:
        n_x, n_t = self.n_x, self.n_t
        scale = np.maximum(np.abs(gain).max(axis=1), 1e-12)
        root_c = np.sqrt(2.0 * cost)
        used = weights > 0
        self._a[:, :n_x] = np.where(used[:, None], gain / scale[:, None] / root_c, 0.0)
        e_coef = np.where(self._hard | ~used, 0.0, 1.0 / (np.sqrt(2.0 * np.where(used, weights, 1.0)) * scale))
        self._a[:, n_x:] = np.diag(e_coef)
        b = np.where(used, rhs / scale, 0.0)
        self._lb[:n_x], self._ub[:n_x] = root_c * x_lo, root_c * x_hi
        free_e = ~self._hard & used
        self._lb[n_x:], self._ub[n_x:] = np.where(free_e, -np.inf, 0.0), np.where(free_e, np.inf, 0.0)
        problem = self._qpsolvers.Problem(self._p, self._q, A=self._a, b=b, lb=self._lb, ub=self._ub)
        self.stats[self.solver] += 1
        solution = self._qpsolvers.solve_problem(problem, solver=self.solver, initvals=self._previous)
        z = solution.x
        if not solution.found or z is None or not np.all(np.isfinite(z)):
            self._previous = None
            return QPResult(x=np.full(n_x, np.nan), error=np.full(n_t, np.nan),
                            status=f"{self.solver}: no solution", ok=False)
        self._previous = z
        x = np.clip(z[:n_x] / root_c, x_lo, x_hi)
        return QPResult(x=x, error=rhs - gain @ x, status=f"solved ({self.solver})", ok=True)
