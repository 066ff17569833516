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
No MuJoCo here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

OSQP_SETTINGS = dict(verbose=False, eps_abs=1e-7, eps_rel=1e-7, polishing=True, max_iter=20000, adaptive_rho_interval=25,
                     warm_starting=True, adaptive_rho=True, check_termination=10)
SOLVED = {"solved", "solved inaccurate"}
# ADMM that runs out of iterations has a usable point when the constraints are met: with the slow
# target any activation inside its bounds is feasible (the tracking rows are soft, e absorbs the
# rest), so the iterate clipped to the bounds is used; with the fast target only if the primal
# residual (scaled row units) is below PRIMAL_FEASIBLE. Such steps are counted (``suboptimal``).
PRIMAL_FEASIBLE = 1e-6


@dataclass
class QPResult:
    x: np.ndarray
    error: np.ndarray     # acceleration error e per tracked joint, rad/s^2
    status: str
    ok: bool
    suboptimal: bool = False


class TrackingQP:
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

    @staticmethod
    def _csc_coordinates(matrix: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
        cols = np.repeat(np.arange(matrix.shape[1]), np.diff(matrix.indptr))
        return matrix.indices.copy(), cols

    def solve(self, gain: np.ndarray, rhs: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray,
              weights: np.ndarray, cost: np.ndarray) -> QPResult:
        """``gain`` (n_t, n_x) = G; ``rhs`` = qdd* - qdd0; ``cost`` per x (1 in Eq. 3)."""
        n_x, n_t = self.n_x, self.n_t
        scale = np.maximum(np.abs(gain).max(axis=1), 1e-12)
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
        status = str(result.info.status)
        finite = result.x is not None and np.all(np.isfinite(result.x))
        suboptimal = finite and status == "maximum iterations reached" and (
            not self.fast or result.info.prim_res < PRIMAL_FEASIBLE)
        ok = finite and (status in SOLVED or suboptimal)
        if not ok:
            return QPResult(x=np.full(n_x, np.nan), error=np.full(n_t, np.nan), status=status, ok=False)
        x = np.clip(result.x[:n_x], x_lo, x_hi)
        error = rhs - gain @ x
        return QPResult(x=x, error=error, status=status, ok=True, suboptimal=suboptimal)
