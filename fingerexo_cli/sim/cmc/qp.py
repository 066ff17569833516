"""Static-optimisation QP of the CMC (Eq. 3), solved each control interval.

Variables x: the actuator variables (muscle/exotendon activations, reserve controls); e the
acceleration error of the tracked joints, e = qdd* - qdd(x). Eq. (3) reads

    min  sum_i c_i x_i^2 + sum_j w_j e_j^2
    s.t. (G x)_j + e_j = qdd*_j - qdd0_j,     x_min <= x <= x_max

with G the acceleration per unit x (rows: tracked joints) and c = 1 (the reserves' 1/tau_opt^2). The
"fast" target fixes e = 0 on the rows given as ``hard`` (the tracked finger joints; joints without an
actuator of their own, such as the exoskeleton's rocking links, stay soft). A finger's rows are ~1e6
rad/s^2 per unit activation and the tracking weights 1e3, so the plain form's cost is conditioned
~1e15; every solver path below sees a scaled form instead.

Default (``cmc.solver: daqp``): DAQP (Arnstrom, Bemporad & Axehill 2022, IEEE Trans. Automatic Control
67(8), a dual active-set solver with recursive LDL' updates) called directly, on the least-distance form
in which the cost is the identity: x' = sqrt(2c) x, e' = sqrt(2w) e, row j divided by s_j = max_i |G_ji|,

    min 1/2 |[x', e']|^2   s.t.   (G/s) diag(1/sqrt(2c)) x' + diag(1/(sqrt(2w) s)) e' = r/s,
                                  sqrt(2c) x_min <= x' <= sqrt(2c) x_max

(e' leaves the hard rows of the fast target; a row of weight 0 is left out). Each solve starts from
the previous interval's working set (the bounds active in its solution), which from one interval to
the next is mostly right: ~1.0 DAQP iterations per QP on the finger's trial, 1.3 on the hand's. Where DAQP reports no optimum (cycling, iteration limit, infeasible) OSQP
takes that step, warm-started. ``cmc.solver: osqp`` is OSQP every step (:class:`TrackingQP`); any other
name is a solver of qpsolvers (:class:`QpsolversQP`, the same scaled form). An earlier hand-written
certified active-set step (to commit f8049fd) was dropped: on the finger's and the hand's trials DAQP
gave the same optima (to 4e-15 on the finger, and more accurately on the hand) at a quarter of its time.
No MuJoCo here.
"""

from __future__ import annotations

import signal
from dataclasses import dataclass

import math

import daqp
import numpy as np
import osqp
import scipy.sparse as sp
from numba import njit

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
# DAQP's feasibility tolerance on the bounds, in the scaled variables x' = sqrt(2c) x (the rows are
# equalities, solved exactly); its other settings are its defaults.
DAQP_PRIMAL_TOL = 1e-10


@dataclass
class QPResult:
    x: np.ndarray
    error: np.ndarray     # acceleration error e per tracked joint, rad/s^2
    status: str
    ok: bool
    suboptimal: bool = False


class TrackingQP:
    """Eq. (3) in OSQP (Stellato et al. 2020, Math. Programming Computation 12), set up once and updated
    each interval: z = [x, e_hat], e_hat_j = e_j / s_j, so that row j of the equality reads
    (G x)_j / s_j + e_hat_j = r_j / s_j with entries at most 1; the cost of e_hat_j is w_j s_j^2.
    The sparsity pattern never changes: P is diagonal, A = [[I, 0], [G/s, I], [0, I]] with G dense.
    OSQP warm-starts from its previous solution."""

    def __init__(self, n_x: int, n_t: int, fast: bool = False, hard: np.ndarray | None = None):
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
        self._a_rows = a_matrix.indices.copy()
        self._a_cols = np.repeat(np.arange(a_matrix.shape[1]), np.diff(a_matrix.indptr))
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
        self.stats = {"daqp": 0, "osqp": 0}

    def solve(self, gain: np.ndarray, rhs: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray,
              weights: np.ndarray, cost: np.ndarray) -> QPResult:
        """``gain`` (n_t, n_x) = G; ``rhs`` = qdd* - qdd0; ``cost`` per x (1 in Eq. 3)."""
        n_x, n_t = self.n_x, self.n_t
        scale = _row_scale(gain)
        self.stats["osqp"] += 1
        self._a_dense[n_x:n_x + n_t, :n_x] = gain / scale[:, None]
        self._p_diag[:n_x] = 2.0 * cost
        self._p_diag[n_x:] = 2.0 * weights * scale**2
        self._lower[:n_x] = x_lo
        self._upper[:n_x] = x_hi
        self._lower[n_x:n_x + n_t] = rhs / scale
        self._upper[n_x:n_x + n_t] = rhs / scale
        self._solver.update(Px=self._p_diag, Ax=self._a_dense[self._a_rows, self._a_cols],
                            l=self._lower, u=self._upper)
        result = self._solver.solve(raise_error=False)
        if result.info.status_val == OSQP_SIGINT:
            result = self._after_ctrl_c()
        status = str(result.info.status)
        finite = result.x is not None and np.all(np.isfinite(result.x))
        suboptimal = finite and status == "maximum iterations reached" and (
            not self.fast or result.info.prim_res < PRIMAL_FEASIBLE)
        if not (finite and (status in SOLVED or suboptimal)):
            return _failed(n_x, n_t, status)
        x = np.clip(result.x[:n_x], x_lo, x_hi)
        return QPResult(x=x, error=rhs - gain @ x, status=status, ok=True, suboptimal=suboptimal)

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


def _row_scale(gain: np.ndarray) -> np.ndarray:
    """s_j = max_i |G_ji| (at least 1e-12): the rows' scale."""
    return np.maximum(np.abs(gain).max(axis=1), 1e-12)


def _failed(n_x: int, n_t: int, status: str) -> QPResult:
    return QPResult(x=np.full(n_x, np.nan), error=np.full(n_t, np.nan), status=status, ok=False)


@njit(cache=True)
def _np_max(a: float, b: float) -> float:
    """NumPy's clip lower step: a if a is NaN, else (a if a > b else b)."""
    if a != a:
        return a
    return a if a > b else b


@njit(cache=True)
def _np_min(a: float, b: float) -> float:
    """NumPy's clip upper step: a if a is NaN, else (a if a < b else b)."""
    if a != a:
        return a
    return a if a < b else b


@njit(cache=True)
def _least_distance_form(gain, rhs, x_lo, x_hi, weights, cost, hard, a, lower, upper, sense, root_c, x_top) -> bool:
    """The least-distance form of the module docstring into ``a``, ``lower``, ``upper``, ``sense`` (DAQP's
    arrays), ``root_c`` = sqrt(2c) and ``x_top`` (x_hi, or x_lo where pinned); True where ``sense`` changed.
    Operation by operation the NumPy expressions it replaced (s_j = max(max_i |G_ji|, 1e-12), NaN kept),
    so the form is the same to the last bit; compiled because its arrays are a dozen long and NumPy's
    per-call cost was ~40 us of a ~55 us solve."""
    n_t, n_x = gain.shape
    changed = False
    for j in range(n_x):
        root_c[j] = math.sqrt(2.0 * cost[j])
        pinned = x_hi[j] <= x_lo[j]
        lower[j] = root_c[j] * x_lo[j]
        x_top[j] = x_lo[j] if pinned else x_hi[j]
        upper[j] = root_c[j] * x_top[j]
        flag = 5 if pinned else 0
        if sense[j] != flag:
            sense[j] = flag
            changed = True
    for i in range(n_t):
        s = abs(gain[i, 0])
        for j in range(1, n_x):
            g = abs(gain[i, j])
            if s != s or g != g:
                s = s + g
            elif g > s:
                s = g
        if not (s != s) and s < 1e-12:
            s = 1e-12
        for j in range(n_x):
            a[i, j] = gain[i, j] / (s * root_c[j])
        used = weights[i] > 0
        for l in range(n_t):
            a[i, n_x + l] = 0.0
        if used and not hard[i]:
            a[i, n_x + i] = 1.0 / (math.sqrt(2.0 * weights[i]) * s)
        row = rhs[i] / s
        lower[n_x + i] = row if used else -1e30
        upper[n_x + i] = row if used else 1e30
        flag = 5 if used else 0
        if sense[n_x + i] != flag:
            sense[n_x + i] = flag
            changed = True
    return changed


@njit(cache=True)
def _from_least_distance(z, root_c, x_lo, x_top, x) -> bool:
    """x = clip(z[:n_x] / sqrt(2c), x_lo, x_top) into ``x`` (NumPy's clip, bit for bit); False where a
    value of z is not finite."""
    for j in range(z.shape[0]):
        if not np.isfinite(z[j]):
            return False
    for j in range(x.shape[0]):
        x[j] = _np_min(_np_max(z[j] / root_c[j], x_lo[j]), x_top[j])
    return True


class DaqpQP:
    """Eq. (3) by DAQP on the least-distance form of the module docstring. One DAQP workspace is set up
    on the first solve and updated after: it keeps its working set (the constraints active in the last
    solution) as the next solve's start, so that a step whose active set did not change takes one
    iteration. OSQP (:class:`TrackingQP`) takes a step DAQP does not solve; the workspace is then set up
    afresh."""

    def __init__(self, n_x: int, n_t: int, fast: bool = False, hard: np.ndarray | None = None):
        self._daqp = daqp
        self.n_x, self.n_t, self.fast = n_x, n_t, fast
        self._hard = (np.ones(n_t, dtype=bool) if hard is None else np.asarray(hard, dtype=bool)) & fast
        self._args = (n_x, n_t, fast, hard)
        n = n_x + n_t
        self._h = np.eye(n)
        self._f = np.zeros(n)
        self._a = np.zeros((n_t, n))             # the rows; the first n_x constraints are x's bounds
        self._upper = np.zeros(n_x + n_t)
        self._lower = np.zeros(n_x + n_t)
        self._sense = np.full(n_x + n_t, -1, dtype=np.int32)    # -1: no form set up yet
        self._root_c = np.zeros(n_x)             # sqrt(2 c)
        self._x_top = np.zeros(n_x)              # x's upper bounds, a pinned variable's at its lower
        self._workspace = None
        self._fallback: TrackingQP | None = None
        self.stats = {"daqp": 0, "osqp": 0}

    def solve(self, gain: np.ndarray, rhs: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray,
              weights: np.ndarray, cost: np.ndarray) -> QPResult:
        """``gain`` (n_t, n_x) = G; ``rhs`` = qdd* - qdd0; ``cost`` per x (1 in Eq. 3)."""
        n_x = self.n_x
        # gain keeps its memory layout (the loop's is a transpose): G x below is then NumPy's on the same array
        gain = np.asarray(gain, dtype=np.float64)
        rhs, x_lo, x_hi, weights, cost = (np.ascontiguousarray(v, dtype=np.float64) for v in (rhs, x_lo, x_hi, weights, cost))
        root_c, x_top = self._root_c, self._x_top
        # equalities (sense 5): the rows, and a pinned variable (lo == hi: a device's exotendon)
        changed = _least_distance_form(gain, rhs, x_lo, x_hi, weights, cost, self._hard, self._a, self._lower,
                                       self._upper, self._sense, root_c, x_top)
        flag = 1
        if self._workspace is None or changed:
            self._workspace = self._daqp.Model()
            flag = self._workspace.setup(self._h, self._f, self._a, self._upper, self._lower, self._sense.copy())[0]
            settings = self._workspace.settings
            settings["primal_tol"] = DAQP_PRIMAL_TOL
            self._workspace.settings = settings
        else:
            self._workspace.update(A=self._a, bupper=self._upper, blower=self._lower)
        if flag == 1:             # (a setup that fails, -1 for bounds it finds infeasible, leaves no model to solve)
            z, _, flag, _ = self._workspace.solve()
        x = np.empty(n_x)
        if flag != 1 or not _from_least_distance(np.asarray(z, dtype=float), root_c, x_lo, x_top, x):
            self._workspace = None
            return self._with_osqp(gain, rhs, x_lo, x_top.copy(), weights, cost)
        self.stats["daqp"] += 1
        return QPResult(x=x, error=rhs - gain @ x, status="solved (daqp)", ok=True)

    def _with_osqp(self, *args) -> QPResult:
        if self._fallback is None:
            self._fallback = TrackingQP(*self._args)
        self.stats["osqp"] += 1
        return self._fallback.solve(*args)


BUILT_IN_SOLVERS = ("daqp", "osqp")


def installed_solvers() -> list[str]:
    """Names ``cmc.solver`` accepts: this module's two paths and every solver qpsolvers finds installed."""
    import qpsolvers  # lazy: qpsolvers imports every installed backend (~0.2 s); only cmc.solver needs it

    return [*BUILT_IN_SOLVERS, *sorted(s for s in qpsolvers.available_solvers if s not in BUILT_IN_SOLVERS)]


def make_qp(solver: str, n_x: int, n_t: int, fast: bool = False, hard: np.ndarray | None = None):
    """The QP of ``cmc.solver``: ``daqp`` (DAQP called directly, warm-started; the default), ``osqp``
    (OSQP every step), or any other solver qpsolvers has installed (:class:`QpsolversQP`)."""
    if solver == "daqp":
        return DaqpQP(n_x, n_t, fast=fast, hard=hard)
    if solver == "osqp":
        return TrackingQP(n_x, n_t, fast=fast, hard=hard)
    return QpsolversQP(n_x, n_t, solver, fast=fast, hard=hard)


class QpsolversQP:
    """Eq. (3) through ``qpsolvers.solve_problem`` with a named solver (DAQP, ProxQP, Clarabel, ...),
    dense, warm-started from the previous step's solution where the solver takes initial values. The
    variables are scaled so that the cost is the identity (as for :class:`DaqpQP`; the plain form has a
    cost condition number of ~1e15 on the finger, which dual solvers cannot take):
    x' = sqrt(2 c) x, e' = sqrt(2 w) e (e the acceleration error, rad/s^2), row j divided by s_j:

        min  1/2 |z|^2,   z = [x', e'];   (G/s) diag(1/sqrt(2c)) x' + diag(1/(sqrt(2w) s)) e' = r/s;
        sqrt(2c) x_min <= x' <= sqrt(2c) x_max,   e' = 0 on the hard rows of the fast target.

    A row whose weight is 0 constrains nothing and is left out (its e' fixed at 0); a variable held at
    one value is substituted out."""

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
        self._previous_free: np.ndarray | None = None
        self._sparse = solver in qpsolvers.sparse_solvers and solver not in qpsolvers.dense_solvers
        self.stats = {"daqp": 0, "osqp": 0, solver: 0}

    def solve(self, gain: np.ndarray, rhs: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray,
              weights: np.ndarray, cost: np.ndarray) -> QPResult:
        n_x, n_t = self.n_x, self.n_t
        scale = _row_scale(gain)
        root_c = np.sqrt(2.0 * cost)
        used = weights > 0
        self._a[:, :n_x] = np.where(used[:, None], gain / scale[:, None] / root_c, 0.0)
        e_coef = np.where(self._hard | ~used, 0.0, 1.0 / (np.sqrt(2.0 * np.where(used, weights, 1.0)) * scale))
        self._a[:, n_x:] = np.diag(e_coef)
        b = np.where(used, rhs / scale, 0.0)
        self._lb[:n_x], self._ub[:n_x] = root_c * x_lo, root_c * x_hi
        free_e = ~self._hard & used
        self._lb[n_x:], self._ub[n_x:] = np.where(free_e, -np.inf, 0.0), np.where(free_e, np.inf, 0.0)
        # variables held at one value (a pinned exotendon, e' of a held or unused row) are substituted
        # out: interior-point solvers (Clarabel) take no box of zero width
        fixed = self._lb >= self._ub
        free = ~fixed
        z = np.where(fixed, self._lb, 0.0)
        p, a = self._p[np.ix_(free, free)], self._a[:, free]
        b = b - self._a[:, fixed] @ z[fixed]
        if self._sparse:
            p, a = sp.csc_matrix(p), sp.csc_matrix(a)
        problem = self._qpsolvers.Problem(p, self._q[free], A=a, b=b, lb=self._lb[free], ub=self._ub[free])
        self.stats[self.solver] += 1
        start = self._previous[free] if self._previous is not None and np.array_equal(self._previous_free, free) else None
        solution = self._qpsolvers.solve_problem(problem, solver=self.solver, initvals=start)
        if not solution.found or solution.x is None or not np.all(np.isfinite(solution.x)):
            self._previous = None
            return QPResult(x=np.full(n_x, np.nan), error=np.full(n_t, np.nan),
                            status=f"{self.solver}: no solution", ok=False)
        z[free] = solution.x
        self._previous, self._previous_free = z, free
        x = np.clip(z[:n_x] / root_c, x_lo, np.maximum(x_lo, x_hi))
        return QPResult(x=x, error=rhs - gain @ x, status=f"solved ({self.solver})", ok=True)
