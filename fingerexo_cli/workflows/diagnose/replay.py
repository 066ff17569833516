"""Replay: simulate a model driven by a measured trial's inputs and compare its outputs.

From the trial's first sample, at rest (measured angles, zero velocity, activations equal to the first
excitations), each physics step applies the measured tensions along their exotendons' paths as
generalised forces (Q = -J_t^T T, J_t the tendon Jacobian) and the measured excitations to the muscles,
both interpolated linearly between samples. The outputs are the joint angles at the sample times. The
tensions enter through the exotendons' own actuators, turned for the replay into force inputs
(:func:`tensions_as_inputs`), so MuJoCo forms J_t^T T; a plan without per-step effects is then rolled
out whole in C (``mujoco.rollout``), the others step by step.

Effects (:mod:`fingerexo_cli.model.effects`) enter through a :class:`Plan`: its model (edited
copy), per-step joint moments and damping, the exotendon force transmitted (slack, friction) and the
sensors' offsets. Per 1 ms physics step: ~10 us rolled out, ~15 us stepped from Python.

Multiple shooting (``segment_s``, the fit's objective): the replay is restarted every ``segment_s``
from the measured state, so that each segment predicts ``segment_s`` ahead of a state the finger had.
The restart sets every measured joint's angle and speed from the trial's angles smoothed by a
Savitzky-Golay filter (RESTART_WINDOW_S, cubic; the speed its derivative), the unmeasured state
(activations, unmeasured joints) carried on. A finger that constant cable tensions do not hold still
is unstable open loop: over a whole trial a small change of a parameter can carry the replay onto
another posture, so that the residual of one long replay jumps as the parameter moves; short segments
keep the residual a smooth function of it (Bock and Plitt, 1984, multiple shooting for parameter
estimation).
"""

from __future__ import annotations

import contextlib

from dataclasses import astuple, dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import rollout
from scipy.signal import savgol_filter

from fingerexo_cli.model.effects import MIN_SPEED_RAD_S, CableLosses, Plan, lost_to_slack_N
from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.index import named

RESTART_WINDOW_S = 0.15      # the smoothing of the measured angles a segment starts from


@dataclass
class Replay:
    time_s: np.ndarray
    angle_rad: dict[str, np.ndarray]
    velocity_rad_s: dict[str, np.ndarray] | None = None
    delivered_N: dict[str, np.ndarray] | None = None     # per exotendon: the tension that reached the finger

    def residual(self, trial: MeasuredTrial) -> dict[str, np.ndarray]:
        """measured - simulated, per output channel present in both."""
        return {j: trial.angle_rad[j] - self.angle_rad[j] for j in trial.angle_rad if j in self.angle_rad}

    def rms(self, trial: MeasuredTrial) -> dict[str, float]:
        return {j: float(np.sqrt(np.mean(r**2))) for j, r in self.residual(trial).items()}


@contextlib.contextmanager
def cables_as_measured(model: mujoco.MjModel, exotendons: list[str]):
    """The exotendon actuators off, passive (pretension) force included, while a measured cable tension
    is applied: the tension sensor reads the whole cable tension."""
    names = set(named(model).actuator_names)
    ids = [named(model).actuator(e) for e in exotendons if e in names]
    saved = model.actuator_biastype[ids].copy()
    model.actuator_biastype[ids] = int(mujoco.mjtBias.mjBIAS_NONE)
    try:
        yield
    finally:
        model.actuator_biastype[ids] = saved


@contextlib.contextmanager
def tensions_as_inputs(model: mujoco.MjModel, actuators: list[int]):
    """The actuators ``actuators`` (tendon transmissions) as pure force inputs while a measured tension
    is applied: force = -ctrl / gear (ctrl the tension, N; the cable pulls, shortening its tendon), no
    activation lag (a first-order filter of time constant 1e-12 s evaluated early: its activation is
    this step's ctrl exactly), no bias, no limits."""
    ids = np.asarray(actuators, dtype=int)
    fields = ("actuator_dyntype", "actuator_dynprm", "actuator_actearly", "actuator_gaintype", "actuator_gainprm",
              "actuator_biastype", "actuator_ctrllimited", "actuator_actlimited", "actuator_forcelimited")
    saved = {f: getattr(model, f)[ids].copy() for f in fields}
    model.actuator_dyntype[ids] = int(mujoco.mjtDyn.mjDYN_FILTEREXACT)
    model.actuator_dynprm[ids] = 0.0
    model.actuator_dynprm[ids, 0] = 1e-12
    model.actuator_actearly[ids] = 1
    model.actuator_gaintype[ids] = int(mujoco.mjtGain.mjGAIN_FIXED)
    model.actuator_gainprm[ids] = 0.0
    model.actuator_gainprm[ids, 0] = -1.0 / model.actuator_gear[ids, 0]
    model.actuator_biastype[ids] = int(mujoco.mjtBias.mjBIAS_NONE)
    for f in ("actuator_ctrllimited", "actuator_actlimited", "actuator_forcelimited"):
        getattr(model, f)[ids] = 0
    try:
        yield
    finally:
        for f, values in saved.items():
            getattr(model, f)[ids] = values


def replay_measured(model: mujoco.MjModel | Plan, trial: MeasuredTrial, exotendons: list[str],
           outputs: list[str] | None = None, segment_s: float | None = None) -> Replay:
    """Simulate ``model`` (a nominal MjModel or a :class:`Plan` of effects on one) under ``trial``'s inputs;
    ``segment_s``: restarted from the measured state every ``segment_s`` (multiple shooting), one replay
    of the whole trial from its first sample where None."""
    plan = model if isinstance(model, Plan) else Plan(model=model, exotendons=list(exotendons))
    m = plan.model
    names = set(named(m).actuator_names)
    cables = [named(m).actuator(e) for e in dict.fromkeys(list(exotendons) + list(trial.tension_N)) if e in names]
    with cables_as_measured(m, exotendons), tensions_as_inputs(m, cables), _restored_per_step_values(m):
        return _replay(plan, trial, exotendons, outputs, segment_s)


@contextlib.contextmanager
def _restored_per_step_values(m: mujoco.MjModel):
    """The replay sets a power-law damping (``dof_damping``), Stribeck friction (``dof_frictionloss``) and
    tendon friction (``tendon_frictionloss``) on the plan's model each step: put them back afterwards, so every replay of a plan starts alike."""
    damping, friction, dof_friction = m.dof_damping.copy(), m.tendon_frictionloss.copy(), m.dof_frictionloss.copy()
    try:
        yield
    finally:
        m.dof_damping[:] = damping
        m.tendon_frictionloss[:] = friction
        m.dof_frictionloss[:] = dof_friction


class Restarts(NamedTuple):
    """Where and to what a replay restarts (:func:`restarts`): the physics steps, the measured joints'
    qpos and dof addresses, and their angles (rad) and speeds (rad/s) at those steps (a row per step)."""
    steps: np.ndarray
    qadr: np.ndarray
    dofs: np.ndarray
    angle_rad: np.ndarray
    speed_rad_s: np.ndarray


def restarts(plan: Plan, trial: MeasuredTrial, sim_t: np.ndarray, segment_s: float | None) -> Restarts:
    """The replay's restarts every ``segment_s`` after the first sample (none where ``segment_s`` is None
    or not shorter than the trial), from the measured angles smoothed (:data:`RESTART_WINDOW_S`) and
    mapped through the plan's sensors."""
    m = plan.model
    in_model = set(named(m).joint_names)
    joints = [j for j in trial.angle_rad if j in in_model]
    qadr = np.array([named(m).qpos(j) for j in joints], dtype=int)
    dofs = np.array([named(m).dof(j) for j in joints], dtype=int)
    if not segment_s or segment_s >= trial.time_s[-1] - trial.time_s[0] or not joints:
        none = np.zeros((0, len(joints)))
        return Restarts(np.zeros(0, dtype=int), qadr, dofs, none, none)
    dt_sample = float(np.median(np.diff(trial.time_s)))
    every = max(int(round(segment_s / dt_sample)), 1)
    samples = np.arange(every, len(trial.time_s), every)
    steps = np.searchsorted(sim_t, trial.time_s[samples] - 1e-9)
    window = max(int(round(RESTART_WINDOW_S / dt_sample)) | 1, 5)
    angle = np.empty((len(samples), len(joints)))
    speed = np.empty_like(angle)
    for i, j in enumerate(joints):
        q = plan.sensors.from_sensor(j, trial.angle_rad[j])
        angle[:, i] = savgol_filter(q, window, 3)[samples]
        speed[:, i] = savgol_filter(q, window, 3, deriv=1, delta=dt_sample)[samples]
    return Restarts(steps, qadr, dofs, angle, speed)


def _replay(plan: Plan, trial: MeasuredTrial, exotendons: list[str], outputs: list[str] | None,
            segment_s: float | None = None) -> Replay:
    m = plan.model
    data = mujoco.MjData(m)
    joints = outputs or named(m).joint_names
    for joint, values in trial.angle_rad.items():
        data.qpos[named(m).qpos(joint)] = plan.sensors.from_sensor(joint, values[0])
    names = list(trial.tension_N)
    tendon = np.array([named(m).tendon_of(e) for e in names], dtype=int)
    cable_ids = np.array([named(m).actuator(e) for e in names], dtype=int)
    muscle_ids = np.array([named(m).actuator(n) for n in trial.excitation], dtype=int)
    t0 = trial.time_s[0]
    dt = m.opt.timestep
    n_steps = int(np.ceil((trial.time_s[-1] - t0) / dt)) + 1
    sim_t = t0 + dt * np.arange(n_steps)
    # a load cell at the finger gives the delivered tension: the transmission (slack, friction) is measured
    measured = np.array([trial.finger_tension_N.get(e, trial.tension_N[e]) for e in names])
    index = [plan.exotendons.index(e) if e in plan.exotendons and e not in trial.finger_tension_N else -1
             for e in names]
    slack = np.array([[plan.cables.slack_N[i], plan.cables.slack_smooth_N[i]] if i >= 0 else [0.0, 0.0] for i in index]).reshape(-1, 2)
    pulled = np.array([np.interp(sim_t, trial.time_s, row) for row in measured]).reshape(len(names), n_steps)
    tension = (pulled - lost_to_slack_N(pulled, slack[:, :1], slack[:, 1:])).T
    mu = np.array([plan.cables.mu[i] if i >= 0 else 0.0 for i in index])
    wrap = np.array([plan.cables.wrap[i] if i >= 0 else 0.0 for i in index])
    rubbing = (mu > 0) | (wrap > 0)
    friction_tendons, friction_cols = tendon[rubbing], np.nonzero(rubbing)[0]
    rub = CableLosses(mu[rubbing], wrap[rubbing], np.zeros(len(friction_cols)), np.zeros(len(friction_cols)))
    excitation = (np.array([np.interp(sim_t, trial.time_s, trial.excitation[n]) for n in trial.excitation]).T
                  if muscle_ids.size else np.zeros((n_steps, 0)))
    if muscle_ids.size:
        act = m.actuator_actadr[muscle_ids]
        has = act >= 0
        data.act[act[has]] = excitation[0, has]
    ctrl = np.zeros((n_steps, m.nu))
    ctrl[:, cable_ids] = tension
    ctrl[:, muscle_ids] = excitation
    data.ctrl[:] = 0.0
    mujoco.mj_forward(m, data)

    qadr = np.array([named(m).qpos(j) for j in joints], dtype=int)
    dofs = np.array([named(m).dof(j) for j in joints], dtype=int)
    restart = restarts(plan, trial, sim_t, segment_s)
    if plan.per_step:
        sim_q, sim_v, sim_delivered = _stepped(plan, data, ctrl, tension, qadr, dofs, tendon, friction_tendons,
                                               friction_cols, rub, restart)
    else:
        sim_q, sim_v = _rolled_out(m, data, ctrl, qadr, dofs, restart)
        sim_delivered = tension
    angles, velocities = {}, {}
    finite = np.all(np.isfinite(sim_q))
    for i, j in enumerate(joints):
        q = np.interp(trial.time_s, sim_t, sim_q[:, i]) if finite else np.full(len(trial.time_s), np.nan)
        angles[j] = plan.sensors.to_sensor(j, q)
        velocities[j] = np.interp(trial.time_s, sim_t, sim_v[:, i]) if finite else np.full(len(trial.time_s), np.nan)
    delivered = {e: np.interp(trial.time_s, sim_t, sim_delivered[:, i]) for i, e in enumerate(names)}
    return Replay(trial.time_s.copy(), angles, velocities, delivered)


def _rolled_out(m: mujoco.MjModel, data: mujoco.MjData, ctrl: np.ndarray, qadr: np.ndarray,
                dofs: np.ndarray, restart: Restarts) -> tuple[np.ndarray, np.ndarray]:
    """Angles and speeds at the start of every step, each segment between restarts (none: the whole
    trial) in one ``mujoco.rollout`` call."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    states = np.empty((len(ctrl), mujoco.mj_stateSize(m, spec)))
    mujoco.mj_getState(m, data, states[0], spec)
    q_at = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
    v_at = q_at + m.nq
    bounds = [0, *restart.steps.tolist(), len(ctrl) - 1]
    for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        if i > 0:                 # the state the last segment reached, its measured joints set to the data
            states[a, q_at + restart.qadr] = restart.angle_rad[i - 1]
            states[a, v_at + restart.dofs] = restart.speed_rad_s[i - 1]
        if b > a:
            segment, _ = rollout.rollout(m, data, states[a][None], ctrl[None, a:b])
            states[a + 1:b + 1] = segment[0]
    return states[:, q_at + qadr], states[:, v_at + dofs]


def _scalar_passive_terms(plan: Plan) -> tuple[list[tuple], list[tuple]] | None:
    """The plan's double-exponential terms (dof, qadr, q_lo, q_hi, k_ext, k_flex, w) and dead-band terms
    (dof, qadr, rest, k, play), for the loop to compute with Python floats (and one ``np.exp`` call): the
    numbers of :meth:`Plan.add_passive_moments`. None where a cubic term or two terms on one dof need the
    general formula."""
    dofs = [t.dof for t in plan.exponential_moments] + [t.dof for t in plan.dead_band_moments]
    if plan.cubic_moments or len(set(dofs)) < len(dofs):
        return None
    return ([astuple(t) for t in plan.exponential_moments], [astuple(t) for t in plan.dead_band_moments])


def _stepped(plan: Plan, data: mujoco.MjData, ctrl: np.ndarray, tension: np.ndarray, qadr: np.ndarray,
             dofs: np.ndarray, tendon: np.ndarray, friction_tendons: np.ndarray, friction_cols: np.ndarray,
             rub: CableLosses, restart: Restarts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The replay step by step, for the plans whose effects act on the state each step. Passive moments of
    the angles are set before the step (the acceleration stage reads them); a friction level (Stribeck,
    tendon), from the step's velocities after it, for the constraints the next step makes (its
    ``frictionloss`` is read where the position stage builds them); a power-law damping, set from the
    state's speeds between the velocity stage (whose passive force reads the last step's value) and the
    integration, splits the step (``mj_step1``, set, ``mj_step2``). The loop does per step only what
    changes (the numbers of :meth:`Plan.add_passive_moments` and :meth:`CableLosses.friction_N`, in fewer
    calls). ``restart``: the measured joints' states set before those steps (:func:`restarts`)."""
    m = plan.model
    n_steps = len(ctrl)
    restart_at = {int(k): i for i, k in enumerate(restart.steps)}
    pd_dof, pd_base, pd_c, pd_exponent = plan.power_damping_arrays()
    pd_n = pd_exponent - 1.0
    has_nl, has_pd, has_friction = plan.has_passive_moments, pd_dof.size > 0, friction_cols.size > 0
    st_dof = plan.stribeck_dofs
    split = has_pd
    scalar_terms = _scalar_passive_terms(plan) if has_nl else None
    double_exponentials, dead_bands = scalar_terms or ([], [])
    exps = np.empty(2)
    reeled_in, drawn_out = rub.friction_factors()
    col_of_tendon: dict[int, int] = {}
    for col, t in enumerate(tendon):
        col_of_tendon.setdefault(int(t), col)
    qpos_at, qvel_at = np.empty((n_steps, m.nq)), np.empty((n_steps, m.nv))
    sim_delivered = tension.copy()
    qfrc = np.zeros(m.nv)
    qpos, qvel, applied, data_ctrl = data.qpos, data.qvel, data.qfrc_applied, data.ctrl
    friction_type = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_TENDON)
    for k in range(n_steps):
        if k in restart_at:
            qpos[restart.qadr] = restart.angle_rad[restart_at[k]]
            qvel[restart.dofs] = restart.speed_rad_s[restart_at[k]]
        qpos_at[k] = qpos
        qvel_at[k] = qvel
        if split:
            mujoco.mj_step1(m, data)
        if scalar_terms:
            for dof, qa, lo, hi, k_ext, k_flex, width in double_exponentials:
                q = float(qpos[qa])
                exps[0] = -(q - lo) / width
                exps[1] = (q - hi) / width
                np.exp(exps, out=exps)
                applied[dof] = 0.0 + (k_ext * exps[0] - k_flex * exps[1])
            for dof, qa, rest, stiffness, play in dead_bands:
                x = float(qpos[qa]) - rest
                beyond = abs(x) - play
                beyond = 0.0 if beyond < 0.0 else beyond               # np.maximum(., 0), NaN kept
                sign = 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0 if x == 0.0 else x     # np.sign, NaN kept
                applied[dof] = 0.0 - stiffness * (sign * beyond)
        elif has_nl:
            qfrc[:] = 0.0
            plan.add_passive_moments(qpos, qfrc)
            applied[:] = qfrc
        if has_pd:
            speed = np.maximum(np.abs(qvel[pd_dof]), MIN_SPEED_RAD_S)
            m.dof_damping[pd_dof] = pd_base + pd_c * speed ** pd_n
        data_ctrl[:] = ctrl[k]
        if split:
            mujoco.mj_step2(m, data)
        else:
            mujoco.mj_step(m, data)
        if st_dof.size:
            m.dof_frictionloss[st_dof] = plan.stribeck_frictionloss(qvel_at[k, st_dof])
        if has_friction:
            m.tendon_frictionloss[friction_tendons] = tension[k, friction_cols] * np.where(
                data.ten_velocity[friction_tendons] < 0.0, reeled_in, drawn_out)
        # the friction constraint's force along a cable (+: lengthening) takes its share off the pull
        if has_friction and data.nefc:
            efc_type, efc_id, efc_force = data.efc_type, data.efc_id, data.efc_force
            for row in range(data.nefc):
                if efc_type[row] == friction_type:
                    col = col_of_tendon.get(int(efc_id[row]))
                    if col is not None:
                        sim_delivered[k, col] -= efc_force[row]
    return qpos_at[:, qadr], qvel_at[:, dofs], sim_delivered
