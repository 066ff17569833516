"""Activation dynamics over one control interval: the activations an excitation held for the interval
reaches, and the excitation that reaches a wanted activation.

MuJoCo's ``muscle`` dynamics (tau = tau_act (0.5 + 1.5 a) rising, tau_deact / (0.5 + 1.5 a) falling;
Millard et al. 2013 as MuJoCo implements them) and ``filter`` (tau = dynprm[0]) are integrated as MuJoCo
does, by Euler steps of dt, N = interval / dt of them: with u held, a moves monotonically towards it,
a_{n+1} - u = (a_n - u) (1 - dt / tau(a_n)). tau is refreshed every ACTIVATION_CHUNK steps and held
within a chunk, where the recursion is then exact: a chunk of k steps multiplies a - u by (1 - dt/tau)^k.

The recursion runs twice per control interval (the QP's bounds, and the excitation for its answer) on
a handful of actuators: compiled (numba), as a loop over the actuators and the chunks, it costs about a
microsecond where NumPy's calls on arrays of seven cost about sixty; the arithmetic is NumPy's, operation
by operation, so the results are the same to the last bit (tests/sim/cmc/test_activation.py).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

ACTIVATION_CHUNK = 2   # steps over which the activation time constant is held (then refreshed)


# the rows of ActivationDynamics._params, per actuator
HAS_STATE, DT_RISE, DT_FALL, S0, S1 = range(5)


@njit(cache=True)
def _clip01(x: float) -> float:
    """np.minimum(np.maximum(x, 0), 1), NaN kept."""
    if x < 0.0:
        x = 0.0
    if x > 1.0:
        x = 1.0
    return x


@njit(cache=True)
def _maximum(x: float, y: float) -> float:
    """np.maximum: the larger, NaN if either is."""
    if x != x or y != y:
        return x + y
    return x if x >= y else y


@njit(cache=True)
def _minimum(x: float, y: float) -> float:
    """np.minimum: the smaller, NaN if either is."""
    if x != x or y != y:
        return x + y
    return x if x <= y else y


@njit(cache=True)
def _clipping(a0, rates_below_one) -> bool:
    """Whether the recursion clips: a rate of 1 or more, or an activation outside [0, 1]."""
    clip = not rates_below_one
    for j in range(a0.shape[0]):
        if not (a0[j] >= 0.0 and a0[j] <= 1.0):
            clip = True
    return clip


@njit(cache=True)
def _reached(a: float, u_free: float, j: int, params, chunks, clip: bool) -> float:
    """Actuator ``j``'s activation after the interval from ``a`` with ``u_free`` held."""
    if params[HAS_STATE, j] == 0.0:
        return u_free
    u = _clip01(u_free)
    rising = u > a
    k_rise = params[DT_RISE, j] if rising else 0.0
    k_fall = 0.0 if rising else params[DT_FALL, j]
    d = a - u
    for steps in chunks:
        if clip:
            s = _clip01(a) * params[S1, j]
        else:
            s = a * params[S1, j]
        s = s + params[S0, j]
        t = k_rise / s
        s = s * k_fall
        t = t + s
        t = 1.0 - t
        if clip:
            t = _maximum(t, 0.0)
        d = d * t**steps
        a = u + d
        d = a - u
    return a


@njit(cache=True)
def _final_activation(a0, u_free, params, chunks, rates_below_one, out):
    """The recursion of the module docstring for each row of ``u_free`` (rows x actuators) into ``out``."""
    clip = _clipping(a0, rates_below_one)
    for i in range(u_free.shape[0]):
        for j in range(a0.shape[0]):
            out[i, j] = _reached(a0[j], u_free[i, j], j, params, chunks, clip)


@njit(cache=True)
def _reachable(a0, u_lo, u_hi, params, chunks, rates_below_one, lo_out, hi_out):
    """Per actuator, the activations reached with ``u_lo`` and ``u_hi`` held, the smaller into ``lo_out``."""
    clip = _clipping(a0, rates_below_one)
    for j in range(a0.shape[0]):
        lo = _reached(a0[j], u_lo[j], j, params, chunks, clip)
        hi = _reached(a0[j], u_hi[j], j, params, chunks, clip)
        lo_out[j] = _minimum(lo, hi)
        hi_out[j] = _maximum(lo, hi)


@njit(cache=True)
def _current(act, ctrl, has_state, act_read, ids, out):
    """Per actuator, its activation state, or its control where it has none."""
    for j in range(out.shape[0]):
        if has_state[j]:
            out[j] = act[act_read[j]] if act.shape[0] > 0 else 0.0
        else:
            out[j] = ctrl[ids[j]]


@njit(cache=True)
def _decay_base(a0, a_target, params, out):
    """Per actuator, max(1 - dt/tau, 0) with tau at the interval's mean activation: raised to the N-th power
    by NumPy (:meth:`ActivationDynamics.excitation`), whose power of an array is not the C library's."""
    for j in range(a0.shape[0]):
        a_mid = _clip01(0.5 * (a0[j] + a_target[j]))
        scale = params[S0, j] + params[S1, j] * a_mid
        rate = params[DT_RISE, j] / scale if a_target[j] > a0[j] else params[DT_FALL, j] * scale
        out[j] = _maximum(1.0 - rate, 0.0)


@njit(cache=True)
def _excitation(a0, a_target, u_lo, u_hi, decayed, params, chunks, rates_below_one, out):
    """The rest of :meth:`ActivationDynamics.excitation` per actuator into ``out``, from ``decayed`` =
    (1 - dt/tau)^N."""
    clip = _clipping(a0, rates_below_one)
    for j in range(a0.shape[0]):
        a, target = a0[j], a_target[j]
        if params[HAS_STATE, j] == 0.0:
            out[j] = _minimum(_maximum(target, u_lo[j]), u_hi[j])
            continue
        gain = _maximum(1.0 - decayed[j], 1e-12)
        u0 = (target - a * (1.0 - gain)) / gain
        reached0 = _reached(a, u0, j, params, chunks, clip)
        reached1 = _reached(a, u0 + 1e-3, j, params, chunks, clip)
        slope = _maximum((reached1 - reached0) / 1e-3, 1e-6)
        u = u0 + (target - reached0) / slope
        out[j] = _minimum(_maximum(u, u_lo[j]), u_hi[j])


class ActivationDynamics:
    """Reachable activations over one interval and the excitations that reach them."""

    def __init__(self, model: mujoco.MjModel, actuator_ids: np.ndarray, interval_s: float):
        self.ids = np.asarray(actuator_ids, dtype=int)
        self.dt = float(model.opt.timestep)
        self.n_steps = max(1, int(round(interval_s / self.dt)))
        dyntype = model.actuator_dyntype[self.ids]
        self.has_state = dyntype != int(mujoco.mjtDyn.mjDYN_NONE)
        self.is_muscle = dyntype == int(mujoco.mjtDyn.mjDYN_MUSCLE)
        self.tau_rise = np.where(self.is_muscle, model.actuator_dynprm[self.ids, 0], model.actuator_dynprm[self.ids, 0])
        self.tau_fall = np.where(self.is_muscle, model.actuator_dynprm[self.ids, 1], model.actuator_dynprm[self.ids, 0])
        self.act_index = np.where(self.has_state, model.actuator_actadr[self.ids] + model.actuator_actnum[self.ids] - 1, -1)
        self._act_read = np.maximum(self.act_index, 0)
        self._chunks = [min(ACTIVATION_CHUNK, self.n_steps - i) for i in range(0, self.n_steps, ACTIVATION_CHUNK)]
        self._dt_rise = self.dt / np.maximum(self.tau_rise, 1e-9)
        self._dt_fall = self.dt / np.maximum(self.tau_fall, 1e-9)
        # tau's activation factor 0.5 + 1.5 a (muscles) or 1 (filters) as s0 + s1 a
        self._s0 = np.where(self.is_muscle, 0.5, 1.0)
        self._s1 = np.where(self.is_muscle, 1.5, 0.0)
        # With every per-step rate below 1 (dt < tau / 2 rising, dt < tau_deact / 2 falling for muscles)
        # the Euler factor 1 - rate never needs its floor at 0 and an activation inside [0, 1] stays there.
        s_max = np.where(self.is_muscle, 2.0, 1.0)
        s_min = np.where(self.is_muscle, 0.5, 1.0)
        self._rates_below_one = bool(np.all(self._dt_rise / s_min < 1.0) and np.all(self._dt_fall * s_max < 1.0))
        self._params = np.ascontiguousarray(np.vstack([self.has_state.astype(float), self._dt_rise, self._dt_fall,
                                                       self._s0, self._s1]))
        self._chunk_steps = np.array(self._chunks, dtype=np.int64)

    def current(self, data: mujoco.MjData) -> np.ndarray:
        """Current activation (or the last control, for actuators without a state)."""
        out = np.empty(len(self.ids))
        _current(data.act, data.ctrl, self.has_state, self._act_read, self.ids, out)
        return out

    def final_activation(self, a0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Activation after the interval with constant excitation ``u`` (a vector, or rows evaluated
        together): the recursion of the module docstring, compiled."""
        rows = u if (isinstance(u, np.ndarray) and u.ndim == 2 and u.dtype == np.float64
                     and u.flags.c_contiguous) else np.ascontiguousarray(np.atleast_2d(u), dtype=float)
        out = np.empty(rows.shape)
        _final_activation(np.ascontiguousarray(a0, dtype=float), rows, self._params, self._chunk_steps,
                          self._rates_below_one, out)
        return out if np.ndim(u) == 2 else out[0]

    def reachable(self, a0: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray,
                  out: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The lowest and highest activations reachable over the interval from ``a0`` with excitations in
        [``u_lo``, ``u_hi``] (into ``out``'s two arrays where given)."""
        lo, hi = (np.empty(len(u_lo)), np.empty(len(u_lo))) if out is None else out
        _reachable(np.ascontiguousarray(a0, dtype=float), np.ascontiguousarray(u_lo, dtype=float),
                   np.ascontiguousarray(u_hi, dtype=float), self._params, self._chunk_steps, self._rates_below_one,
                   lo, hi)
        return lo, hi

    def excitation(self, a0: np.ndarray, a_target: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray) -> np.ndarray:
        """Excitation whose final activation is ``a_target``: the first-order solution with tau at the
        interval's mean activation, u0 = (a_T - a_0 (1 - g)) / g with g = 1 - (1 - dt/tau)^N, then one
        secant step on the recursion; within [u_lo, u_hi]."""
        a0 = np.ascontiguousarray(a0, dtype=float)
        a_target = np.ascontiguousarray(a_target, dtype=float)
        base = np.empty(len(a0))
        _decay_base(a0, a_target, self._params, base)
        out = np.empty(len(a0))
        _excitation(a0, a_target, np.ascontiguousarray(u_lo, dtype=float), np.ascontiguousarray(u_hi, dtype=float),
                    base**self.n_steps, self._params, self._chunk_steps, self._rates_below_one, out)
        return out
