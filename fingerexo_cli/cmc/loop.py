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

from fingerexo_cli.cmc.dynamics import ActivationDynamics, Linearizer
from fingerexo_cli.cmc.qp import TrackingQP
from fingerexo_cli.errors import SpecError
from fingerexo_cli.model.build import BuiltModel
from fingerexo_cli.reference import Reference
from fingerexo_cli.spec.schema import CMCSettings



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


def excitation_limits(built: BuiltModel, bounds: dict[str, tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Per-muscle excitation bounds: the actuator's ctrlrange narrowed by the spec's bounds."""
    m = built.model
    ids = built.muscle_ids
    lo = np.where(m.actuator_ctrllimited[ids] > 0, m.actuator_ctrlrange[ids, 0], 0.0)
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


def run_cmc(built: BuiltModel, cmc: CMCSettings, reference: Reference, duration_s: float,
            excitation_bounds: dict[str, tuple[float, float]] | None = None,
            device=None) -> Trajectory:
    """Track ``reference`` for ``duration_s``; returns the :class:`Trajectory` (status inside).
    Effects an augmented model lists (``fingerexo diagnose``) act through MuJoCo's passive callback."""
    from fingerexo_cli.diagnose.augment import PassiveEffects

    with PassiveEffects(built.model):
        return _run_cmc(built, cmc, reference, duration_s, excitation_bounds, device)


def _run_cmc(built: BuiltModel, cmc: CMCSettings, reference: Reference, duration_s: float,
             excitation_bounds: dict[str, tuple[float, float]] | None, device) -> Trajectory:
    m = built.model
    data = mujoco.MjData(m)
    tracked = list(cmc.weights)
    missing = [j for j in tracked if j not in reference.joints]
    if missing:
        raise SpecError(f"cmc.weights: joints {missing} have no reference trajectory")
    ref_index = np.array([reference.joints.index(j) for j in tracked])
    dofs = np.array([built.joint_dof(j) for j in tracked])
    qadr = np.array([built.joint_qpos(j) for j in tracked])
    weights = np.array([cmc.weights[j] for j in tracked])
    primary_mask = weights >= cmc.primary_weight
    primary = [j for j, p in zip(tracked, primary_mask) if p]

    muscles, reserves = built.muscle_ids, built.reserve_ids
    x_ids = np.concatenate([muscles, reserves])
    n_mus, n_x, n_t = len(muscles), len(x_ids), len(tracked)
    u_lo, u_hi = excitation_limits(built, excitation_bounds or {})
    # Reserve variables are torques (N m) so that all columns of the QP are of one scale; their cost
    # (tau / tau_opt)^2 equals the control squared of Eq. (3).
    r_gear = m.actuator_gear[reserves, 0]
    r_lo, r_hi = m.actuator_ctrlrange[reserves, 0] * r_gear, m.actuator_ctrlrange[reserves, 1] * r_gear
    cost = np.concatenate([np.ones(n_mus), 1.0 / r_gear**2])
    var_scale = np.concatenate([np.ones(n_mus), 1.0 / r_gear])

    interval = cmc.interval_s
    n_sub = max(1, int(round(interval / m.opt.timestep)))
    n_steps = max(1, int(round(duration_s / interval)))
    lin = Linearizer(m, horizon_s=interval)
    dyn = ActivationDynamics(m, muscles, interval)
    qp = TrackingQP(n_x, n_t, fast=(cmc.target == "fast"), hard=primary_mask)
    limit_rad = np.deg2rad(cmc.error_limit_deg)

    traj = Trajectory(
        time_s=np.arange(n_steps) * interval, qpos=np.zeros((n_steps, m.nq)), qvel=np.zeros((n_steps, m.nv)),
        act=np.zeros((n_steps, m.na)), ctrl=np.zeros((n_steps, m.nu)), actuator_force=np.zeros((n_steps, m.nu)),
        active_force=np.zeros((n_steps, m.nu)), activation=np.zeros((n_steps, m.nu)),
        qfrc_actuator=np.zeros((n_steps, m.nv)),
        qacc_error=np.zeros((n_steps, n_t)), q_ref=np.zeros((n_steps, n_t)), tracked=tracked, tracked_dof=dofs,
        tracked_qpos=qadr, primary=primary, bound_active=np.zeros((n_steps, m.nu), dtype=bool))
    ref_qdd_all = reference.evaluate(traj.time_s + interval)[2][:, ref_index]
    now_q, now_qd, _ = reference.evaluate(traj.time_s)
    ref_now, ref_qd_now = now_q[:, ref_index], now_qd[:, ref_index]
    bound_limits = (u_hi < 1.0) | (u_lo > 0.0)

    set_initial_state(built, data, reference)
    hook = DeviceHook(built, data, device, reference, interval) if device is not None else None
    init_lo, init_hi = u_lo.copy(), u_hi.copy()
    if hook is not None:
        a_dev = hook.activations(0.0, data, lin, muscles)
        init_lo[hook.x_pos] = a_dev
        init_hi[hook.x_pos] = a_dev
    if cmc.initial_equilibrium:
        _initial_activations(m, data, lin, qp, x_ids, muscles, dyn, dofs, reference, ref_index, weights,
                             cost, var_scale, init_lo, init_hi, r_lo, r_hi)
    if hook is not None:
        hook.command(data)

    gain_index = np.ix_(x_ids, dofs)
    clock = time.perf_counter
    t_mujoco = t_qp = t_lin = 0.0
    n_suboptimal = 0
    start = clock()
    k_done = 0
    for k in range(n_steps):
        t0 = clock()
        mujoco.mj_step1(m, data)
        t_mujoco += clock() - t0
        traj.qpos[k] = data.qpos
        traj.qvel[k] = data.qvel
        traj.act[k] = data.act
        traj.q_ref[k] = ref_now[k]
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            traj.status, traj.reason = "infeasible", f"state diverged (non-finite) at t = {data.time:.3f} s"
            break
        err = data.qpos[qadr] - ref_now[k]
        worst = np.abs(err[primary_mask]).max() if primary_mask.any() else 0.0
        if worst > limit_rad:
            j = tracked[int(np.argmax(np.where(primary_mask, np.abs(err), -1)))]
            traj.status = "infeasible"
            traj.reason = f"tracking error {np.rad2deg(worst):.1f} deg at {j} exceeds {cmc.error_limit_deg:g} deg at t = {traj.time_s[k]:.3f} s"
            break

        t0 = clock()
        lin.linearize(data)
        t_lin += clock() - t0
        qdd_des = ref_qdd_all[k] + cmc.kv * (ref_qd_now[k] - data.qvel[dofs]) + cmc.kp * (ref_now[k] - data.qpos[qadr])
        gain = lin.qacc_per_unit[gain_index].T * var_scale
        rhs = qdd_des - lin.qacc0[dofs]
        a0 = dyn.current(data)
        a_lo, a_hi = dyn.reachable(a0, u_lo, u_hi)
        if hook is not None:
            # The device is a known input to the patient's CMC: its exotendons are fixed at the
            # activation they will reach over the interval under the device's current command
            # (MuJoCo's own activation dynamics), so the QP resolves only the muscles' share.
            a_dev = hook.predicted_activation(data, lin, dyn, a0)
            a_lo[hook.x_pos] = a_dev
            a_hi[hook.x_pos] = a_dev
        t0 = clock()
        result = qp.solve(gain, rhs, np.concatenate([a_lo, r_lo]), np.concatenate([a_hi, r_hi]), weights, cost)
        t_qp += clock() - t0
        if not result.ok:
            traj.status, traj.reason = "infeasible", f"QP {result.status} at t = {traj.time_s[k]:.3f} s"
            break
        n_suboptimal += result.suboptimal
        u = dyn.excitation(a0, result.x[:n_mus], u_lo, u_hi)
        data.ctrl[muscles] = u
        if hook is not None:
            hook.command(data)              # the exotendons follow the device, not the QP
            u = data.ctrl[muscles]
        data.ctrl[reserves] = result.x[n_mus:] / r_gear
        traj.qacc_error[k] = result.error
        traj.bound_active[k, muscles] = bound_limits & ((u >= u_hi - 1e-9) & (u_hi < 1.0) | (u <= u_lo + 1e-9) & (u_lo > 0.0))

        t0 = clock()
        if hook is not None:
            hook.tick(data, lin)
        mujoco.mj_step2(m, data)
        t_mujoco += clock() - t0
        traj.ctrl[k] = data.ctrl
        traj.actuator_force[k] = data.actuator_force
        traj.qfrc_actuator[k] = data.qfrc_actuator
        traj.activation[k] = data.ctrl
        traj.activation[k, muscles] = a0
        traj.active_force[k] = lin.force_per_unit * traj.activation[k]
        t0 = clock()
        if hook is None:
            for _ in range(n_sub - 1):
                mujoco.mj_step(m, data)
        else:
            for _ in range(n_sub - 1):
                mujoco.mj_step1(m, data)
                hook.tick(data, lin)
                mujoco.mj_step2(m, data)
        t_mujoco += clock() - t0
        k_done = k + 1
    traj.wall_s = clock() - start
    traj.extras["qp_suboptimal_steps"] = np.array(n_suboptimal)
    # QPs (the initial equilibrium's included) solved by the certified active-set step / by OSQP
    traj.extras["qp_active_set_steps"] = np.array(qp.stats["active_set"])
    traj.extras["qp_osqp_steps"] = np.array(qp.stats["osqp"])
    if hook is not None:
        traj.extras["device_tension_N"] = np.array(hook.tension_log) if hook.tension_log else np.zeros((0, 0))
        traj.extras["device_torque_Nm"] = np.array(device.history) if device.history else np.zeros((0, 0))
        traj.extras["device_time_s"] = np.array(hook.time_log)
        stiffness = getattr(device, "stiffness_history", None)
        if stiffness:
            traj.extras["device_stiffness_Nm_per_rad"] = np.array(stiffness)
    traj.extras["timing_s"] = np.array([t_mujoco, t_qp, t_lin, traj.wall_s - t_mujoco - t_qp - t_lin])
    if traj.status != "ok":
        _truncate(traj, k_done)
        traj.t_end_s = float(k_done * interval)
    else:
        traj.t_end_s = float(n_steps * interval)
    return traj


EXO_OF = {"mcp": "exo_prox", "pip": "exo_mid", "dip": "exo_dist"}


class DeviceHook:
    """Runs a :class:`fingerexo_cli.control.DeviceController` at its own rate inside the CMC loop, on the
    simulation's own steps: every ``1 / rate_hz`` it reads the sensors and commands the exotendons, whose
    tension then follows through the actuator's own activation dynamics in MuJoCo (the motor's lag, 10 ms
    in the shipped model). The command is held between updates; a rate above 1 / timestep updates every
    step.

    To the patient's CMC the device is a known input: each interval the exotendons enter the QP fixed at
    the mean activation they reach over the interval under the current command (inverted by nothing: the
    QP solves only the muscles' share of what is left).

    Sensors: the exotendon tensions (one step old) and, per finger joint, an angle and its velocity. With
    ``angle_sensor = "encoder"`` (default) these are the exoskeleton's joint encoders
    theta_j = q_j + q_exo_j - q_exo_(j-1) (the exo's own joint between links j-1 and j; q_exo = 0 for a
    model without exoskeleton joints), which differ from the finger's angles by the links' rocking on
    their straps; with ``"finger"`` the finger joint angles themselves (a calibrated estimate, e.g. an
    instrumented glove). The device's moment arms R (finger joints x exotendons) are read from the model
    at the initial pose (pulleys: constant)."""

    def __init__(self, built: BuiltModel, data: mujoco.MjData, device, reference: Reference, interval: float):
        m = built.model
        self.built, self.device, self.reference = built, device, reference
        self.joints = [j for j in ("mcp", "pip", "dip") if j in built.joint_names]
        self.exo = [EXO_OF[j] if EXO_OF[j] in built.joint_names else None for j in self.joints]
        self.ids = np.asarray(built.exotendon_ids, dtype=int)
        self.x_pos = np.array([int(np.where(built.muscle_ids == i)[0][0]) for i in self.ids], dtype=int)
        self.ref_index = np.array([reference.joints.index(j) for j in self.joints])
        self.qadr = np.array([built.joint_qpos(j) for j in self.joints], dtype=int)
        self.dofs = np.array([built.joint_dof(j) for j in self.joints], dtype=int)
        self.sensor = getattr(device, "angle_sensor", "encoder")
        if self.sensor not in ("encoder", "finger"):
            raise SpecError(f"device.angle_sensor: {self.sensor!r} is not 'encoder' or 'finger'")
        moment = np.zeros((m.nu, m.nv))
        mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                                data.moment_colind)
        device.moment_arm_m = -moment[np.ix_(self.ids, self.dofs)].T
        device.reset()
        self.timestep = float(m.opt.timestep)
        self.period = max(1, int(round(1.0 / (device.rate_hz * self.timestep))))   # simulation steps
        self.dt = self.period * self.timestep
        self._steps = 0
        self.target = np.zeros(len(self.ids))          # commanded activation of each exotendon
        self.tension_log: list[np.ndarray] = []
        self.time_log: list[float] = []

    def sensors(self, t: float, data: mujoco.MjData):
        from fingerexo_cli.control import SensorReadings

        q, w = data.qpos[self.qadr], data.qvel[self.dofs]
        if self.sensor == "encoder":
            qe = np.array([data.qpos[self.built.joint_qpos(e)] if e else 0.0 for e in self.exo])
            we = np.array([data.qvel[self.built.joint_dof(e)] if e else 0.0 for e in self.exo])
            angle = q + qe - np.r_[0.0, qe[:-1]]
            velocity = w + we - np.r_[0.0, we[:-1]]
        else:
            angle, velocity = q.copy(), w.copy()
        ref_q, ref_w, _ = self.reference.evaluate(t)
        tension = -data.actuator_force[self.ids]
        return SensorReadings(t, angle, velocity, tension, ref_q[self.ref_index], ref_w[self.ref_index])

    def activations(self, t, data, lin, muscles) -> np.ndarray:
        """The first update (t = 0, before the initial equilibrium): the commanded activations."""
        lin.linearize(data)
        self.update(t, data, lin)
        return self.target

    def update(self, t, data, lin, muscles=None) -> None:
        tension = self.device.tensions(self.sensors(t, data), self.dt)
        self.tension_log.append(tension)
        self.time_log.append(float(t))
        per_unit = -lin.force_per_unit[self.ids]
        self.target = np.clip(tension / np.maximum(per_unit, 1e-9), 0.0, 1.0)

    def command(self, data: mujoco.MjData) -> None:
        data.ctrl[self.ids] = self.target

    def tick(self, data: mujoco.MjData, lin) -> None:
        """Before each simulation step (after ``mj_step1``): update at the device's rate, then command."""
        if self._steps > 0 and self._steps % self.period == 0:
            self.update(float(data.time), data, lin)
        self._steps += 1
        self.command(data)

    def predicted_activation(self, data, lin, dyn, a0: np.ndarray) -> np.ndarray:
        """Mean activation of the exotendons over the coming interval under the current command."""
        u = a0.copy()
        u[self.x_pos] = self.target
        a_end = dyn.final_activation(a0, u)
        return 0.5 * (a0[self.x_pos] + a_end[self.x_pos])


def _initial_activations(m, data, lin, qp, x_ids, muscles, dyn, dofs, reference, ref_index, weights, cost,
                         var_scale, u_lo, u_hi, r_lo, r_hi) -> None:
    """Static optimisation at t = 0 with steady-state bounds: activations that hold the start posture."""
    _, _, qdd0 = reference.evaluate(0.0)
    for _ in range(3):
        mujoco.mj_forward(m, data)
        lin.linearize(data)
        gain = lin.qacc_per_unit[x_ids][:, dofs].T * var_scale
        rhs = qdd0[ref_index] - lin.qacc0[dofs]
        result = qp.solve(gain, rhs, np.concatenate([u_lo, r_lo]), np.concatenate([u_hi, r_hi]), weights, cost)
        if not result.ok:
            return
        n_mus = len(muscles)
        has_state = dyn.has_state
        data.act[dyn.act_index[has_state]] = result.x[:n_mus][has_state]
        data.ctrl[muscles] = result.x[:n_mus]
        data.ctrl[x_ids[n_mus:]] = result.x[n_mus:] * var_scale[n_mus:]
    mujoco.mj_forward(m, data)


def _truncate(traj: Trajectory, n: int) -> None:
    for name in ("time_s", "qpos", "qvel", "act", "ctrl", "actuator_force", "active_force", "activation", "qfrc_actuator",
                 "qacc_error", "q_ref", "bound_active"):
        setattr(traj, name, getattr(traj, name)[:n])
