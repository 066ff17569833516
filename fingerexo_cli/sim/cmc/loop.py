"""Computed muscle control (Thelen & Anderson 2006, as in OpenSim's CMC) on a MuJoCo model.

Each control interval T (default 10 ms), at time t:
1. desired accelerations for the end of the interval: the reference's acceleration there plus PD
   feedback on the current errors, as OpenSim's CMC_Joint does,
   qdd*(t+T) = qdd_ref(t+T) + kv (qd_ref(t) - qd(t)) + kp (q_ref(t) - q(t))
   (errors taken against the reference at t+T would lead the motion by T qd: 1.5 deg at the elbow);
2. static optimisation (Eq. 3, :mod:`qp`) over activations reachable within T from the current ones,
   with the forces linear in activation at the current fibre length and velocity (:mod:`dynamics`);
3. excitations that reach those activations over T (inverted activation dynamics);
4. forward simulation in MuJoCo over T with those excitations: tracking error is a result.

A failed QP, a non-finite state or a tracking error beyond ``error_limit_deg`` ends the trial with
status ``infeasible``, the reason and the time. Nothing raises out of the loop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numba import njit

from fingerexo_cli.config.trial import CMCSettings
from fingerexo_cli.errors import SpecError
from fingerexo_cli.model.augment import PassiveEffects
from fingerexo_cli.model.build import BuiltModel
from fingerexo_cli.sim.cmc.activation import ActivationDynamics
from fingerexo_cli.sim.cmc.dynamics import Linearizer
from fingerexo_cli.sim.cmc.hooks import ControllerInLoop, DeviceHook, NoDevice
from fingerexo_cli.sim.cmc.qp import DaqpQP, QpsolversQP, TrackingQP, make_qp
from fingerexo_cli.sim.reference import Reference


@dataclass
class Trajectory:
    """Time series of one CMC trial, sampled at the start of every control interval."""

    time_s: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    actuator_force: np.ndarray      # MuJoCo sign: muscles pull with negative force
    active_force: np.ndarray        # gain * activation (MuJoCo sign)
    activation: np.ndarray          # per actuator: activation, or control for actuators without a state
    qfrc_actuator: np.ndarray       # net actuator generalised force per dof (N m)
    qfrc_limit: np.ndarray          # generalised force of the joint-range stops per dof (N m)
    qacc_error: np.ndarray          # QP acceleration error per tracked joint, rad/s^2
    q_ref: np.ndarray               # reference angle per tracked joint, rad
    tracked: list[str]
    tracked_dof: np.ndarray
    tracked_qpos: np.ndarray
    primary: list[str]
    bound_active: np.ndarray        # per actuator: True where an excitation bound below 1 / above 0 binds
    status: str = "ok"
    reason: str = ""
    t_end_s: float = 0.0
    wall_s: float = 0.0
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.time_s)


# A joint the reference holds moves over an interval by its tracking error only; its column of the
# stiffness K (dynamics.py) is taken where that error exceeds this (a start off the reference, a push).
HELD_COLUMN_ERROR_DEG = 0.1


def excitation_limits(built: BuiltModel, bounds: dict[str, tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Per-actuator control bounds: the actuator's ctrlrange narrowed by the spec's bounds. Without a
    ctrlrange: [0, 1] for an actuator with activation dynamics (a muscle's excitation), [-1, 1] for one
    without (a motor's unit command, either direction)."""
    m = built.model
    ids = built.muscle_ids
    stateless = m.actuator_dyntype[ids] == int(mujoco.mjtDyn.mjDYN_NONE)
    lo = np.where(m.actuator_ctrllimited[ids] > 0, m.actuator_ctrlrange[ids, 0], np.where(stateless, -1.0, 0.0))
    hi = np.where(m.actuator_ctrllimited[ids] > 0, m.actuator_ctrlrange[ids, 1], 1.0)
    for k, i in enumerate(ids):
        name = built.actuator_names[i]
        if name in bounds:
            lo[k] = max(lo[k], bounds[name][0])
            hi[k] = min(hi[k], bounds[name][1])
    return lo, hi


def set_initial_state(built: BuiltModel, data: mujoco.MjData, reference: Reference) -> None:
    q0, qd0, _ = reference.evaluate(0.0)
    for name, q, qd in zip(reference.joints, q0, qd0):
        data.qpos[built.joint_qpos(name)] = q
        data.qvel[built.joint_dof(name)] = qd
    mujoco.mj_forward(built.model, data)


@dataclass
class Problem:
    """The indices, bounds and scales of one trial's QP, fixed for the whole loop.

    Columns are the muscles' activations, then the reserves' torques (N m), so that all columns are of
    one scale; a reserve's cost (tau / tau_opt)^2 equals the control squared of Eq. (3)."""

    tracked: list[str]
    ref_index: np.ndarray           # tracked joint -> column of the reference
    dofs: np.ndarray                # tracked joint -> dof
    qadr: np.ndarray                # tracked joint -> qpos address
    weights: np.ndarray             # Eq. (3) tracking weights
    primary_mask: np.ndarray        # tracked finger joints (hard constraints with target 'fast')
    muscles: np.ndarray             # actuator ids of the QP's activation columns
    reserves: np.ndarray            # actuator ids of the reserve columns
    u_lo: np.ndarray                # excitation bounds of the muscles
    u_hi: np.ndarray
    r_gear: np.ndarray              # reserve optimal torque, N m
    r_lo: np.ndarray                # reserve torque bounds, N m
    r_hi: np.ndarray
    cost: np.ndarray
    var_scale: np.ndarray           # column -> actuator control
    root_dofs: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # free roots' dofs (6 each)
    root_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0))   # the pose they are held at (qpos0)
    root_qadr: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # its qpos addresses
    root_weight: float = 0.0

    @property
    def rows(self) -> np.ndarray:
        """The dofs of the QP's rows: the tracked joints', then the free roots'."""
        return np.concatenate([self.dofs, self.root_dofs])

    @property
    def row_weights(self) -> np.ndarray:
        return np.concatenate([self.weights, np.full(len(self.root_dofs), self.root_weight)])

    @property
    def row_hard(self) -> np.ndarray:
        return np.concatenate([self.primary_mask, np.ones(len(self.root_dofs), dtype=bool)])

    @property
    def x_ids(self) -> np.ndarray:
        return np.concatenate([self.muscles, self.reserves])

    @property
    def primary(self) -> list[str]:
        return [j for j, p in zip(self.tracked, self.primary_mask) if p]

    @property
    def bound_limits(self) -> np.ndarray:
        """Muscles whose excitation bounds are narrower than [0, 1]."""
        return (self.u_hi < 1.0) | (self.u_lo > 0.0)

    def bounds(self, a_lo: np.ndarray, a_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate([a_lo, self.r_lo]), np.concatenate([a_hi, self.r_hi])


def make_problem(built: BuiltModel, cmc: CMCSettings, reference: Reference,
                 excitation_bounds: dict[str, tuple[float, float]] | None) -> Problem:
    m = built.model
    tracked = list(cmc.weights)
    missing = [j for j in tracked if j not in reference.joints]
    if missing:
        raise SpecError(f"cmc.weights: joints {missing} have no reference trajectory")
    weights = np.array([cmc.weights[j] for j in tracked])
    muscles = built.muscle_ids
    reserves = np.concatenate([built.reserve_ids, built.residual_ids]).astype(int)
    u_lo, u_hi = excitation_limits(built, excitation_bounds or {})
    r_gear = np.abs(m.actuator_gear[reserves]).max(axis=1)    # a residual's gear is one axis of six
    roots = [m.joint(j).id for j in built.residual_joint]
    root_dofs = np.array([m.jnt_dofadr[j] + k for j in roots for k in range(6)], dtype=int)
    root_qadr = np.array([m.jnt_qposadr[j] + k for j in roots for k in range(7)], dtype=int)
    primary = weights >= cmc.primary_weight
    return Problem(
        tracked=tracked, ref_index=np.array([reference.joints.index(j) for j in tracked]),
        dofs=np.array([built.joint_dof(j) for j in tracked]), qadr=np.array([built.joint_qpos(j) for j in tracked]),
        weights=weights, primary_mask=primary, muscles=muscles, reserves=reserves,
        u_lo=u_lo, u_hi=u_hi, r_gear=r_gear, r_lo=m.actuator_ctrlrange[reserves, 0] * r_gear,
        r_hi=m.actuator_ctrlrange[reserves, 1] * r_gear,
        cost=np.concatenate([np.ones(len(muscles)), 1.0 / r_gear**2]),
        var_scale=np.concatenate([np.ones(len(muscles)), 1.0 / r_gear]),
        root_dofs=root_dofs, root_qpos=m.qpos0[root_qadr].copy(), root_qadr=root_qadr,
        root_weight=float(weights[primary].max()) if primary.any() else DEFAULT_ROOT_WEIGHT)


DEFAULT_ROOT_WEIGHT = 1000.0     # a free root's rows where no joint is primary: the finger joints' weight


class RootError:
    """A free root's pose error in its dofs' space (MuJoCo's free-joint velocity: world translation,
    body-frame rotation), from the pose it is held at: e = q_held (-) q, by ``mj_differentiatePos``."""

    def __init__(self, m: mujoco.MjModel, problem: Problem):
        self.m, self.problem = m, problem
        self._target = np.zeros(m.nq)
        self._diff = np.zeros(m.nv)
        self.any = len(problem.root_dofs) > 0

    def __call__(self, data: mujoco.MjData) -> np.ndarray:
        p = self.problem
        if not self.any:
            return self._diff[:0]
        self._target[:] = data.qpos
        self._target[p.root_qadr] = p.root_qpos
        mujoco.mj_differentiatePos(self.m, self._diff, 1.0, data.qpos, self._target)
        return self._diff[p.root_dofs]


def new_trajectory(m: mujoco.MjModel, problem: Problem, n_steps: int, interval_s: float) -> Trajectory:
    n_t = len(problem.tracked)
    return Trajectory(
        time_s=np.arange(n_steps) * interval_s, qpos=np.zeros((n_steps, m.nq)), qvel=np.zeros((n_steps, m.nv)),
        act=np.zeros((n_steps, m.na)), ctrl=np.zeros((n_steps, m.nu)), actuator_force=np.zeros((n_steps, m.nu)),
        active_force=np.zeros((n_steps, m.nu)), activation=np.zeros((n_steps, m.nu)),
        qfrc_actuator=np.zeros((n_steps, m.nv)), qfrc_limit=np.zeros((n_steps, m.nv)),
        qacc_error=np.zeros((n_steps, n_t)),
        q_ref=np.zeros((n_steps, n_t)), tracked=problem.tracked, tracked_dof=problem.dofs,
        tracked_qpos=problem.qadr, primary=problem.primary, bound_active=np.zeros((n_steps, m.nu), dtype=bool))


def device_hook(built: BuiltModel, data: mujoco.MjData, device, reference: Reference,
                interval_s: float) -> DeviceHook:
    return NoDevice() if device is None else ControllerInLoop(built, data, device, reference, interval_s)


def run_cmc(built: BuiltModel, cmc: CMCSettings, reference: Reference, duration_s: float,
            excitation_bounds: dict[str, tuple[float, float]] | None = None,
            device=None) -> Trajectory:
    """Track ``reference`` for ``duration_s``; returns the :class:`Trajectory` (status inside).
    Effects an augmented model lists (``fingerexo diagnose``) act through MuJoCo's passive callback;
    ``device`` (a :class:`fingerexo_cli.control.DeviceController`) drives the exotendons."""
    with PassiveEffects(built.model):
        return _run_cmc(built, cmc, reference, duration_s, excitation_bounds, device)


def _failure(traj: Trajectory, k: int, data: mujoco.MjData, problem: Problem, cmc: CMCSettings) -> str | None:
    """Why the trial ends at interval ``k`` (non-finite state, tracking error past the limit), or None."""
    finite, worst, worst_at = _tracking_check(data.qpos, data.qvel, problem.qadr, traj.q_ref[k], problem.primary_mask)
    if not finite:
        return f"state diverged (non-finite) at t = {data.time:.3f} s"
    if worst > np.deg2rad(cmc.error_limit_deg):
        return (f"tracking error {np.rad2deg(worst):.1f} deg at {problem.tracked[worst_at]} exceeds "
                f"{cmc.error_limit_deg:g} deg at t = {traj.time_s[k]:.3f} s")
    return None


@njit(cache=True)
def _tracking_check(qpos, qvel, qadr, q_ref, primary):
    """(every position and velocity finite, the largest |q - q_ref| over the primary joints (0 without
    one), the first joint where it is)."""
    for x in qpos:
        if not np.isfinite(x):
            return False, 0.0, -1
    for x in qvel:
        if not np.isfinite(x):
            return False, 0.0, -1
    worst, worst_at = -1.0, -1
    for i in range(qadr.shape[0]):
        if primary[i]:
            e = abs(qpos[qadr[i]] - q_ref[i])
            if e > worst:
                worst, worst_at = e, i
    return True, (worst if worst_at >= 0 else 0.0), worst_at


@njit(cache=True)
def _qp_inputs(qacc_per_unit, qacc0, x_ids, rows, var_scale, ref_qdd, ref_qd, ref_q, qvel, qpos, dofs, qadr,
               kv, kp, gain, rhs) -> None:
    """The QP's G (rows x variables: qacc per unit of each column, scaled) and the tracked rows of its
    right-hand side, qdd* - qdd0, with qdd* = qdd_ref + kv (qd_ref - qd) + kp (q_ref - q) (step 1 of the
    module docstring). ``rhs``'s rows past the tracked joints (a free root's) are the caller's."""
    for r in range(rows.shape[0]):
        for c in range(x_ids.shape[0]):
            gain[r, c] = qacc_per_unit[x_ids[c], rows[r]] * var_scale[c]
    for i in range(dofs.shape[0]):
        desired = ref_qdd[i] + kv * (ref_qd[i] - qvel[dofs[i]])
        desired = desired + kp * (ref_q[i] - qpos[qadr[i]])
        rhs[i] = desired - qacc0[rows[i]]


@njit(cache=True)
def _bounds_binding(ctrl, muscles, u_lo, u_hi, bound_limits, out) -> None:
    """Per muscle: True where its excitation sits at a bound narrower than [0, 1] (within 1e-9)."""
    for j in range(muscles.shape[0]):
        u = ctrl[muscles[j]]
        at_top = (u >= u_hi[j] - 1e-9) and (u_hi[j] < 1.0)
        at_bottom = (u <= u_lo[j] + 1e-9) and (u_lo[j] > 0.0)
        out[muscles[j]] = bound_limits[j] and (at_top or at_bottom)


def _run_cmc(built: BuiltModel, cmc: CMCSettings, reference: Reference, duration_s: float,
             excitation_bounds: dict[str, tuple[float, float]] | None, device) -> Trajectory:
    m = built.model
    data = mujoco.MjData(m)
    problem = make_problem(built, cmc, reference, excitation_bounds)
    muscles, reserves, dofs, qadr = problem.muscles, problem.reserves, problem.dofs, problem.qadr
    n_mus = len(muscles)
    interval = cmc.interval_s
    n_sub = max(1, int(round(interval / m.opt.timestep)))
    n_steps = max(1, int(round(duration_s / interval)))
    traj = new_trajectory(m, problem, n_steps, interval)
    ref_qdd = reference.evaluate(traj.time_s + interval)[2][:, problem.ref_index]
    now_q, now_qd, _ = reference.evaluate(traj.time_s)
    ref_q, ref_qd = now_q[:, problem.ref_index], now_qd[:, problem.ref_index]
    held = (np.ptp(ref_q, axis=0) == 0.0) if n_steps > 1 else np.zeros(len(dofs), dtype=bool)
    held_error_rad = np.deg2rad(HELD_COLUMN_ERROR_DEG)
    any_held = bool(held.any())
    lin = Linearizer(m, horizon_s=interval, stiffness_dofs=dofs, frequent_dofs=dofs[~held])
    dyn = ActivationDynamics(m, muscles, interval)
    rows, row_weights, n_tracked = problem.rows, problem.row_weights, len(dofs)
    root_error, root_dofs = RootError(m, problem), problem.root_dofs
    qp = make_qp(cmc.solver, len(problem.x_ids), len(rows), fast=(cmc.target == "fast"), hard=problem.row_hard)
    root_drift = np.zeros((n_steps, 2)) if root_error.any else None      # m, rad
    bound_limits = problem.bound_limits

    set_initial_state(built, data, reference)
    lin.note_equality_force(data)
    hook = device_hook(built, data, device, reference, interval)
    if cmc.initial_equilibrium:
        initial_activations(m, data, lin, qp, dyn, problem, reference, hook.start(data, lin))
    else:
        hook.start(data, lin)
    hook.command(data)

    x_ids, var_scale = problem.x_ids, problem.var_scale
    kv, kp = float(cmc.kv), float(cmc.kp)
    gain = np.empty((len(x_ids), len(rows))).T      # the layout NumPy's transpose gave it (G x is BLAS's on it)
    rhs = np.empty(len(rows))
    x_lo, x_hi = problem.bounds(problem.u_lo, problem.u_hi)    # the reserves' part is fixed
    a_lo, a_hi = x_lo[:n_mus], x_hi[:n_mus]                     # views: the muscles' part, each interval
    substeps_at_once = not hook.acts_each_step
    clock = time.perf_counter
    t_mujoco = t_qp = t_lin = 0.0
    n_suboptimal = 0
    start = clock()
    k_done = 0
    for k in range(n_steps):
        t0 = clock()
        mujoco.mj_step1(m, data)
        t_mujoco += clock() - t0
        traj.qpos[k], traj.qvel[k], traj.act[k], traj.q_ref[k] = data.qpos, data.qvel, data.act, ref_q[k]
        reason = _failure(traj, k, data, problem, cmc)
        if reason:
            traj.status, traj.reason = "infeasible", reason
            break

        t0 = clock()
        # K's columns: the joints the reference moves, and a held one where it is off its reference
        lin.linearize(data, dofs[~held | (np.abs(data.qpos[qadr] - ref_q[k]) > held_error_rad)] if any_held else None)
        t_lin += clock() - t0
        _qp_inputs(lin.qacc_per_unit, lin.qacc0, x_ids, rows, var_scale, ref_qdd[k], ref_qd[k], ref_q[k],
                   data.qvel, data.qpos, dofs, qadr, kv, kp, gain, rhs)
        if root_drift is not None:            # a free root is held at its initial pose by its residuals
            e = root_error(data)
            root_drift[k] = np.linalg.norm(e[0:3]), np.linalg.norm(e[3:6])
            rhs[n_tracked:] = (cmc.kp * e - cmc.kv * data.qvel[root_dofs]) - lin.qacc0[root_dofs]
        a0 = dyn.current(data)
        dyn.reachable(a0, problem.u_lo, problem.u_hi, out=(a_lo, a_hi))
        hook.pin(a_lo, a_hi, dyn, a0)       # a device is a known input: the QP solves the muscles' share
        t0 = clock()
        result = qp.solve(gain, rhs, x_lo, x_hi, row_weights, problem.cost)
        t_qp += clock() - t0
        if not result.ok:
            traj.status, traj.reason = "infeasible", f"QP {result.status} at t = {traj.time_s[k]:.3f} s"
            break
        n_suboptimal += result.suboptimal
        data.ctrl[muscles] = dyn.excitation(a0, result.x[:n_mus], problem.u_lo, problem.u_hi)
        hook.command(data)                  # the exotendons follow the device, not the QP
        data.ctrl[reserves] = result.x[n_mus:] / problem.r_gear
        traj.qacc_error[k] = result.error[:n_tracked]
        _bounds_binding(data.ctrl, muscles, problem.u_lo, problem.u_hi, bound_limits, traj.bound_active[k])

        t0 = clock()
        hook.before_substep(data, lin)
        mujoco.mj_step2(m, data)
        t_mujoco += clock() - t0
        traj.ctrl[k], traj.actuator_force[k], traj.qfrc_actuator[k] = data.ctrl, data.actuator_force, data.qfrc_actuator
        limit_torque(m, data, traj.qfrc_limit[k])
        traj.activation[k] = data.ctrl
        traj.activation[k, muscles] = a0
        traj.active_force[k] = lin.force_per_unit * traj.activation[k]
        t0 = clock()
        if substeps_at_once:                # mj_step's n steps are mj_step1 + mj_step2 n times, bit for bit
            if n_sub > 1:
                mujoco.mj_step(m, data, nstep=n_sub - 1)
        else:
            for _ in range(n_sub - 1):
                mujoco.mj_step1(m, data)
                hook.before_substep(data, lin)
                mujoco.mj_step2(m, data)
        lin.note_equality_force(data)
        t_mujoco += clock() - t0
        k_done = k + 1
    traj.wall_s = clock() - start
    traj.extras["qp_suboptimal_steps"] = np.array(n_suboptimal)
    # QPs (the initial equilibrium's included) solved by DAQP / by OSQP (every step with cmc.solver osqp,
    # the steps DAQP leaves otherwise)
    traj.extras["qp_daqp_steps"] = np.array(qp.stats["daqp"])
    traj.extras["qp_osqp_steps"] = np.array(qp.stats["osqp"])
    hook.record(traj.extras)
    traj.extras["timing_s"] = np.array([t_mujoco, t_qp, t_lin, traj.wall_s - t_mujoco - t_qp - t_lin])
    if traj.status != "ok":
        _truncate(traj, k_done)
    traj.t_end_s = float((k_done if traj.status != "ok" else n_steps) * interval)
    # the state at t_end_s (after the last interval, or where the trial stopped): the samples above are
    # each interval's start, so this closes the record (an OpenSim states file ends at final_time too)
    traj.extras["final_qpos"], traj.extras["final_qvel"] = data.qpos.copy(), data.qvel.copy()
    traj.extras["final_activation"] = dyn.current(data)
    traj.extras["final_actuator_length"] = data.actuator_length.copy()
    if root_drift is not None:
        traj.extras["root_drift"] = root_drift[:k_done if traj.status != "ok" else n_steps]
    return traj


def initial_activations(m: mujoco.MjModel, data: mujoco.MjData, lin: Linearizer,
                        qp: DaqpQP | TrackingQP | QpsolversQP, dyn: ActivationDynamics, problem: Problem, reference: Reference,
                        pinned: tuple[np.ndarray, np.ndarray] | None) -> None:
    """Static optimisation at t = 0 with steady-state bounds: activations that hold the start posture
    (``pinned``: a device's QP columns and the activations of its first command, held fixed)."""
    u_lo, u_hi = problem.u_lo.copy(), problem.u_hi.copy()
    if pinned is not None:
        columns, activations = pinned
        u_lo[columns] = u_hi[columns] = activations
    x_ids, rows, var_scale, n_mus = problem.x_ids, problem.rows, problem.var_scale, len(problem.muscles)
    _, _, qdd0 = reference.evaluate(0.0)
    target = np.concatenate([qdd0[problem.ref_index], np.zeros(len(problem.root_dofs))])
    for _ in range(3):
        mujoco.mj_forward(m, data)
        lin.note_equality_force(data)
        lin.linearize(data)
        gain = lin.qacc_per_unit[x_ids][:, rows].T * var_scale
        rhs = target - lin.qacc0[rows]
        result = qp.solve(gain, rhs, *problem.bounds(u_lo, u_hi), problem.row_weights, problem.cost)
        if not result.ok:
            return
        has_state = dyn.has_state
        data.act[dyn.act_index[has_state]] = result.x[:n_mus][has_state]
        data.ctrl[problem.muscles] = result.x[:n_mus]
        data.ctrl[x_ids[n_mus:]] = result.x[n_mus:] * var_scale[n_mus:]
    mujoco.mj_forward(m, data)
    lin.note_equality_force(data)


_LIMIT_JOINT = int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)


def limit_torque(m: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
    """Generalised force (N m per dof) of the hinge and slide range stops in ``data``'s last constraint
    solve, into ``out``: each active limit row's force f >= 0 along its Jacobian, +1 at the lower end
    (distance q - lo), -1 at the upper (hi - q)."""
    n = int(data.nefc)
    if n == 0:
        out[:] = 0.0
        return out
    _limit_torque(data.efc_type, data.efc_id, data.efc_force, n, m.jnt_type, m.jnt_range, m.jnt_qposadr,
                  m.jnt_dofadr, data.qpos, out)
    return out


@njit(cache=True)
def _limit_torque(efc_type, efc_id, efc_force, n, jnt_type, jnt_range, jnt_qposadr, jnt_dofadr, qpos, out) -> None:
    for i in range(out.shape[0]):
        out[i] = 0.0
    for row in range(n):
        if efc_type[row] != _LIMIT_JOINT:
            continue
        joint = efc_id[row]
        if jnt_type[joint] < _SLIDE:
            continue
        lo, hi = jnt_range[joint, 0], jnt_range[joint, 1]
        sign = 1.0 if qpos[jnt_qposadr[joint]] < 0.5 * (lo + hi) else -1.0
        out[jnt_dofadr[joint]] += sign * efc_force[row]


def _truncate(traj: Trajectory, n: int) -> None:
    for name in ("time_s", "qpos", "qvel", "act", "ctrl", "actuator_force", "active_force", "activation", "qfrc_actuator",
                 "qfrc_limit", "qacc_error", "q_ref", "bound_active"):
        setattr(traj, name, getattr(traj, name)[:n])
