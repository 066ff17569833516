"""Screening: fit every candidate effect to the inverse-dynamics residual by linear least squares.

From the measured angles (Savitzky-Golay smoothed and differentiated: q, qd, qdd) MuJoCo's inverse
dynamics gives the generalised force the nominal model needs; subtracting what is known (the muscles'
forces at the measured excitations, and the measured tensions along the exotendons, -J_t^T T) leaves

    r(t) = qfrc_inverse - qfrc_actuator + J_t^T T  ~  tau_eff(t; p)            (one row per dof)

the force of whatever the model lacks. Each effect gives tau_eff linear in its parameters at fixed
shape (:meth:`Effect.regressors`); rows are weighted per dof by 1 / (dF/dq), so the residual reads as
an equivalent angle (rad), and rows of a limited joint within LIMIT_MARGIN_RAD of its limit are left
out (MuJoCo's soft limit makes the inverse force there hypersensitive to the angle). The smoothing
window widens when the angles' second differences show more than NOISY_DEG of sensor noise.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.optimize import lsq_linear
from scipy.signal import savgol_filter

from fingerexo_cli.model.effects import LIBRARY, Effect, EffectInstance
from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.workflows.diagnose.replay import cables_as_measured
from fingerexo_cli.model.index import named

LIMIT_MARGIN_RAD = np.deg2rad(4.0)
SMOOTHING_WINDOW_S = 0.15          # Savitzky-Golay window for low sensor noise ...
NOISY_WINDOW_S = 0.25              # ... and above NOISY_DEG (accelerations from noisy angles need more smoothing)
NOISY_DEG = 0.5
ANGLE_STEP_RAD = 1e-4


def robust_noise_sd(d2: np.ndarray) -> float:
    """White-noise SD from second differences, var(d2 e) = 6 sigma^2, robust to the signal's own
    fast transients: the median of a chi-square(1) variable is 0.4549 of its mean."""
    return float(np.sqrt(np.median(d2**2) / 0.4549 / 6.0))


@dataclass
class ScreenContext:
    model: mujoco.MjModel
    exotendons: list[str]
    qpos: np.ndarray            # (samples, nq)
    qvel: np.ndarray            # (samples, nv)
    qacc: np.ndarray
    tension: np.ndarray         # (samples, n_exo) measured
    excitation: dict[str, np.ndarray]
    tendon_jac: np.ndarray = None   # (samples, n_exo, nv)
    residual: np.ndarray = None     # (samples, nv)
    weight: np.ndarray = None       # (samples, nv): 1/(dF/dq) where used, 0 where left out
    nominal_force: np.ndarray = None    # (samples, nv): F of the nominal model (the residual before any effect)
    _cache: dict = field(default_factory=dict)

    def _forces(self, model: mujoco.MjModel, qpos: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(F, J_t): F = qfrc_inverse - qfrc_actuator + J_t^T T per sample, for ``model``."""
        data = mujoco.MjData(model)
        qpos = self.qpos if qpos is None else qpos
        n = len(qpos)
        force = np.zeros((n, model.nv))
        jac_all = np.zeros((model.ntendon, model.nv))
        tjac = np.zeros((n, len(self.exotendons), model.nv))
        tendon = [named(model).tendon_of(e) for e in self.exotendons]
        muscles = {name: named(model).actuator(name) for name in self.excitation}
        with cables_as_measured(model, self.exotendons):
            self._fill(model, data, qpos, muscles, tendon, jac_all, tjac, force)
        return force, tjac

    def _fill(self, model, data, qpos, muscles, tendon, jac_all, tjac, force) -> None:
        for s in range(len(qpos)):
            data.qpos[:] = qpos[s]
            data.qvel[:] = self.qvel[s]
            data.qacc[:] = self.qacc[s]
            for name, a in muscles.items():
                if model.actuator_actadr[a] >= 0:
                    data.act[model.actuator_actadr[a]] = self.excitation[name][s]
            mujoco.mj_inverse(model, data)
            mujoco.mj_fwdActuation(model, data)       # mj_inverse leaves qfrc_actuator alone
            mujoco.mju_sparse2dense(jac_all, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
            tjac[s] = jac_all[tendon]
            force[s] = data.qfrc_inverse - data.qfrc_actuator + self.tension[s] @ tjac[s]

    def prepare(self) -> "ScreenContext":
        self.residual, self.tendon_jac = self._forces(self.model)
        self.nominal_force = self.residual
        m = self.model
        diag = np.zeros_like(self.residual)
        for j in range(m.njnt):
            diag[:, m.jnt_dofadr[j]] = self.angle_sensitivity(m.joint(j).name)[:, m.jnt_dofadr[j]]
        scale = np.median(np.abs(diag), axis=0)
        scale = np.where(scale > 0, scale, 1.0)
        self.weight = np.tile(1.0 / scale, (len(self.qpos), 1))
        for j in range(m.njnt):
            if m.jnt_limited[j]:
                q = self.qpos[:, m.jnt_qposadr[j]]
                lo, hi = m.jnt_range[j]
                near = (q < lo + LIMIT_MARGIN_RAD) | (q > hi - LIMIT_MARGIN_RAD)
                self.weight[near, m.jnt_dofadr[j]] = 0.0
        return self

    def angle_sensitivity(self, joint: str) -> np.ndarray:
        """dF/dq_joint per sample (samples, nv), by a central difference."""
        key = ("angle", joint)
        if key not in self._cache:
            adr = named(self.model).qpos(joint)
            plus, minus = self.qpos.copy(), self.qpos.copy()
            plus[:, adr] += ANGLE_STEP_RAD
            minus[:, adr] -= ANGLE_STEP_RAD
            self._cache[key] = (self._forces(self.model, plus)[0] - self._forces(self.model, minus)[0]) / (2 * ANGLE_STEP_RAD)
        return self._cache[key]

    def mass_regressor(self, body: str) -> np.ndarray:
        """R with tau_eff = (scale - 1) R for a body's mass and inertia scaled by ``scale``."""
        key = ("mass", body)
        if key not in self._cache:
            heavy = copy.copy(self.model)
            b = heavy.body(body).id
            heavy.body_mass[b] *= 2.0
            heavy.body_inertia[b] *= 2.0
            self._cache[key] = self.force_change(heavy)
        return self._cache[key]

    def force_change(self, edited: mujoco.MjModel) -> np.ndarray:
        """tau_eff of an edit of the model (same sizes): the nominal F less the edited model's F."""
        return self.nominal_force - self._forces(edited)[0]

    def muscle_passive(self, muscle: str) -> np.ndarray:
        """Q_p: the generalised force of a muscle's passive force, per sample."""
        key = ("passive", muscle)
        if key not in self._cache:
            stronger = copy.copy(self.model)
            stronger.actuator_biasprm[named(stronger).actuator(muscle), 7] *= 2.0
            self._cache[key] = self.force_change(stronger)       # F falls by the extra passive force
        return self._cache[key]


def context_from_trials(model: mujoco.MjModel, trials: list[MeasuredTrial], exotendons: list[str],
                        stride: int = 2) -> ScreenContext:
    """Smooth, differentiate and stack ``trials`` (every ``stride``-th sample, after a 0.5 s start)."""
    qs, vs, as_, ts, ex = [], [], [], [], {}
    for trial in trials:
        dt = float(np.median(np.diff(trial.time_s)))
        d2 = np.concatenate([np.diff(q, n=2) for q in trial.angle_rad.values()])
        noise_deg = np.rad2deg(robust_noise_sd(d2))
        window = max(5, int(round((SMOOTHING_WINDOW_S if noise_deg < NOISY_DEG else NOISY_WINDOW_S) / dt)) | 1)
        qpos = np.tile(model.qpos0, (len(trial.time_s), 1))
        qvel = np.zeros((len(trial.time_s), model.nv))
        qacc = np.zeros_like(qvel)
        for joint, angle in trial.angle_rad.items():
            j = named(model).joint(joint)
            qpos[:, model.jnt_qposadr[j]] = savgol_filter(angle, window, 3)
            qvel[:, model.jnt_dofadr[j]] = savgol_filter(angle, window, 3, deriv=1, delta=dt)
            qacc[:, model.jnt_dofadr[j]] = savgol_filter(angle, window, 3, deriv=2, delta=dt)
        keep = np.nonzero(trial.time_s - trial.time_s[0] >= 0.5)[0][::stride]
        qs.append(qpos[keep]); vs.append(qvel[keep]); as_.append(qacc[keep])
        ts.append(np.array([trial.tension_N[e][keep] for e in exotendons]).T)
        for name, u in trial.excitation.items():
            ex.setdefault(name, []).append(u[keep])
    return ScreenContext(model, list(exotendons), np.vstack(qs), np.vstack(vs), np.vstack(as_), np.vstack(ts),
                         {k: np.concatenate(v) for k, v in ex.items()}).prepare()


@dataclass
class ScreenResult:
    name: str
    location: str
    parameters: dict[str, float]
    sse: float          # weighted residual sum of squares after the fit (rad^2)
    sse0: float         # before

    @property
    def reduction(self) -> float:
        return 1.0 - self.sse / self.sse0 if self.sse0 > 0 else 0.0

    def instance(self) -> EffectInstance:
        return EffectInstance(self.name, self.location, dict(self.parameters))


def screen_candidate(ctx: ScreenContext, effect: Effect, location: str,
                     residual: np.ndarray | None = None) -> ScreenResult:
    """One effect at one location fitted to ``residual`` (by default the context's: the nominal model's)."""
    w = ctx.weight.ravel()
    r = (ctx.residual if residual is None else residual).ravel() * w
    sse0 = float(r @ r)
    linear = [p for p in effect.params if not p.shape]
    best = None
    for shape in effect.shape_grid():
        phi = effect.regressors(ctx, location, shape)
        off = effect.offset(ctx, location, shape)
        target = r - (off.ravel() * w if off is not None else 0.0)
        if phi is None or phi.shape[0] == 0:
            coef = np.zeros(0)
            res = target
        else:
            a = (phi.reshape(phi.shape[0], -1) * w).T
            scale = np.maximum(np.linalg.norm(a, axis=0), 1e-300)
            lo = np.array([p.lo for p in linear]) * scale
            hi = np.array([p.hi for p in linear]) * scale
            fit = lsq_linear(a / scale, target, bounds=(lo, hi))
            coef = fit.x / scale
            res = target - a @ coef
        sse = float(res @ res)
        if best is None or sse < best.sse:
            params = {p.name: float(c) for p, c in zip(linear, coef)} | dict(shape)
            best = ScreenResult(effect.name, location, params, sse, sse0)
    return best


def screen(ctx: ScreenContext, effects: list[str] | None = None, residual: np.ndarray | None = None) -> list[ScreenResult]:
    """Every effect at every location fitted to ``residual`` (by default the context's, the nominal
    model's; a diagnosis passes what the effects it has named leave), best (lowest residual) first."""
    results = []
    for name in effects or [n for n, e in LIBRARY.items() if e.screened]:
        effect = LIBRARY[name]
        for location in effect.locations(ctx.model, ctx.exotendons):
            results.append(screen_candidate(ctx, effect, location, residual))
    return sorted(results, key=lambda r: r.sse)
