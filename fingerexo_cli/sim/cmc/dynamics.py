"""The only MuJoCo-facing linearisation of the CMC.

At the current state (after ``mj_step1``: positions, velocities, mass matrix and its factor) the
generalised acceleration is affine in the actuator variables x (activations for actuators with
activation dynamics, controls for those without):

    M qacc = qfrc_passive - qfrc_bias + qfrc_applied + qfrc_constraint + R^T (g * x + b)

with R the actuator moment matrix (``d.actuator_moment``, sparse, expanded here), g the force per
unit activation at the current fibre length and velocity (active force-length x force-velocity for
MuJoCo muscles) and b the activation-independent force (muscle passive force-length). g and b are
MuJoCo's own: ``mj_fwdActuation`` is evaluated at x = 0 and x = 1, so any gain/bias type is handled.
A finger is quasi-static: with phalanx inertias of 1e-7..1e-5 kg m^2, a torque imbalance sets the
velocity within about a millisecond and the joint and muscle stiffness move it towards a new balance
within a few tens, so the instantaneous acceleration says little about the motion over a 10 ms control
interval. The map is therefore taken implicitly over the interval T (backward Euler in position and
velocity, q+ = q + T v+, v+ = v + T qacc, as MuJoCo's implicit integrators do over one step):

    (M - T D - T^2 K) qacc = f(x) + T K v,    D = df/dqvel,  K = df/dqpos

so that qacc is the mean acceleration over the interval. D (joint damping, actuator force-velocity)
and K (joint and tendon springs, gravity, muscle force-length and moment-arm changes; by finite
differences) use the activations at the interval's start; Coriolis derivatives are left out
(MuJoCo's ``implicitfast`` does the same). K's columns are taken for the dofs given as
``stiffness_dofs`` (the CMC passes the tracked joints its reference moves; default every dof): a joint
the trial leaves free (the other fingers of a hand) or holds (the wrist) moves over one interval by
its tracking error only, so that its column changes the tracked joints' forces over the interval only
to second order, and each column costs one evaluation of every tendon path (the hand's 39 wrapped
tendons: ~27 us of a column's ~40 us, 23 columns). On MyoSuite's hand, tracking the index with the 3
moved joints' columns instead of all 23 changes no joint's RMS error by more than 0.01 deg
(benchmarks/bench_cmc.py); the finger's joints all move.

Constraint forces (joint limits, contacts) are held at their value from the last simulation step
(``qfrc_constraint``): a finger resting on a limit is held by it, not by its muscles. Equality
constraints (joints coupled by ``<equality joint>``, closed loops by ``connect`` / ``weld``) are part of
the map instead: held at the last step's force, a coupling would carry yesterday's share of a joint's
torque and the tracked joint behind it would drift. With J the equality rows' Jacobian (``efc_J``) and
a_ref their reference acceleration (``efc_aref``: MuJoCo's own stabilisation of the constraint), the
accelerations satisfy the constraints as hard ones,

    A qacc = f(x) + J^T dlambda,   J qacc = a_ref,   A = M - T D - T^2 K,

dlambda being the change of the constraint force from the last step's (which ``qfrc_constraint``
holds), so qacc = A^-1 f - A^-1 J^T (J A^-1 J^T)^-1 (J A^-1 f - a_ref): affine in x as before. The
constant part uses MuJoCo's soft form, (J A^-1 J^T + R) with R = ``efc_R``, so that the coupling's own
compliance and stabilisation are those the simulation applies; the actuators' columns the exact one.

Activation dynamics over a control interval: :mod:`.activation`.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import mujoco
import numpy as np
from numba import njit
from scipy.linalg.lapack import dgesv as _dgesv


VELOCITY_STEP = 1e-6   # m/s (or rad/s) for the actuator force-velocity derivative
POSITION_STEP = 1e-6   # rad (or m) for the stiffness finite differences


class Linearizer:
    """Reusable buffers for :meth:`linearize`; one per (model, data). ``horizon_s`` is T above
    (0: instantaneous accelerations)."""

    def __init__(self, model: mujoco.MjModel, horizon_s: float = 0.0, stiffness_dofs: np.ndarray | None = None,
                 frequent_dofs: np.ndarray | None = None):
        self.model = model
        self.horizon_s = float(horizon_s)
        self._k_dofs = np.arange(model.nv) if stiffness_dofs is None else np.unique(np.asarray(stiffness_dofs, int))
        # K's columns of ``frequent_dofs`` (those taken every interval) from the model without the
        # tendons that cross none of them (:func:`without_tendons`); the others from the full model
        self._on_reduced = np.zeros(model.nv, dtype=bool)
        self._reduced = None
        if frequent_dofs is not None and len(frequent_dofs):
            crossing = tendons_crossing(model, frequent_dofs)
            if not crossing.all():
                self._reduced = without_tendons(model, ~crossing)
                self._on_reduced[np.asarray(frequent_dofs, int)] = True
                self._reduced_data = mujoco.MjData(self._reduced)
                self._reduced_base = np.zeros(model.nv)
        split = self._on_reduced[self._k_dofs]
        self._k_split = (self._k_dofs[split], self._k_dofs[~split])      # default columns: reduced model, full
        self.mass = np.zeros((model.nv, model.nv))
        self._solve_rhs = np.zeros((model.nv, model.nu + 1))
        self.damping = np.zeros((model.nv, model.nv))
        self.dforce_dvel = np.zeros(model.nu)
        self._force_unit_dv = np.zeros(model.nu)
        self._vel_saved = np.zeros(model.nu)
        self.stiffness = np.zeros((model.nv, model.nv))
        self._scratch = mujoco.MjData(model)
        self._f_base = np.zeros(model.nv)
        self._simple_dofs = bool(np.all(model.jnt_type[model.dof_jntid] >= int(mujoco.mjtJoint.mjJNT_SLIDE)))
        self._dof_qposadr = model.jnt_qposadr[model.dof_jntid].astype(int)
        # The forces differentiated for K need only the kinematics, tendons and actuator transmission
        # of the position stage (not the mass matrix, collisions or constraints); flexes need the rest.
        self._position_stage_light = model.nflex == 0
        self.moment = np.zeros((model.nu, model.nv))
        self.force_per_unit = np.zeros(model.nu)
        self.force_at_zero = np.zeros(model.nu)
        self.qacc0 = np.zeros(model.nv)
        self.qacc_per_unit = np.zeros((model.nu, model.nv))   # row i: qacc from x_i = 1 (minus qacc0)
        self._rhs = np.zeros((model.nu, model.nv))
        self._frc = np.zeros((1, model.nv))
        self._qacc0 = np.zeros((1, model.nv))
        self._act_saved = np.zeros(model.na)
        self._ctrl_saved = np.zeros(model.nu)
        self._eq_jac = np.zeros((0, model.nv))
        self._eq_force = np.zeros(0)
        # MuJoCo clamps ctrl to a limited ctrlrange; x = 0 and x = 1 are outside only where a range
        # excludes them (a motor's [-1, 0]): only then is the clamping switched off for the two evaluations
        limited = model.actuator_ctrllimited > 0
        ranges = model.actuator_ctrlrange
        self._unclamp = bool(np.any(limited & ((ranges[:, 0] > 0.0) | (ranges[:, 1] < 1.0))))
        self._opt = model.opt
        self._views: tuple | None = None
        self._scratch_views = _Views(*(getattr(self._scratch, name) for name in _Views._fields))
        self._reduced_views = (_Views(*(getattr(self._reduced_data, name) for name in _Views._fields))
                               if self._reduced is not None else None)

    def _views_of(self, data: mujoco.MjData) -> "_Views":
        """``data``'s arrays the linearisation reads and writes (fixed-size fields: MuJoCo allocates them
        once per MjData, so the views stay valid), made once per MjData."""
        if self._views is None or self._views[0] is not data:
            self._views = (data, _Views(*(getattr(data, name) for name in _Views._fields)))
        return self._views[1]

    def linearize(self, data: mujoco.MjData, columns: np.ndarray | None = None) -> None:
        """The map at ``data``'s state; ``columns``: the dofs whose K columns are taken this time (default
        ``stiffness_dofs``; the others are 0)."""
        if self.horizon_s > 0.0 and not self._unclamp:
            self._linearize_interval(data, columns)
            return
        m = self.model
        self._act_saved[:] = data.act
        self._ctrl_saved[:] = data.ctrl
        # force at x = 0 and per unit x, the QP's variable (activation, or the control of an actuator
        # without activation state): with MuJoCo's clamping of ctrl to ctrlrange off, so that a motor whose
        # range excludes 0 or 1 (ctrlrange [-1, 0]) is still measured; the QP bounds x to the range.
        opt = self._opt
        flags = opt.disableflags
        if self._unclamp:
            opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
        try:
            data.act[:] = 0.0
            data.ctrl[:] = 0.0
            mujoco.mj_fwdActuation(m, data)
            self.force_at_zero[:] = data.actuator_force
            data.act[:] = 1.0
            data.ctrl[:] = 1.0
            mujoco.mj_fwdActuation(m, data)
            np.subtract(data.actuator_force, self.force_at_zero, out=self.force_per_unit)
        finally:
            if self._unclamp:
                opt.disableflags = flags
        data.act[:] = self._act_saved
        data.ctrl[:] = self._ctrl_saved
        if self.horizon_s > 0.0:
            # d(actuator force)/d(actuator velocity) at the current activations: every actuator's force
            # depends on its own velocity only, so one perturbed call gives them all.
            mujoco.mj_fwdActuation(m, data)
            # K's base point (the forces at the current state), then the velocity probe
            _velocity_probe(data.actuator_force, data.qfrc_passive, data.qfrc_bias, data.qfrc_actuator,
                            data.actuator_velocity, self._force_unit_dv, self._f_base, self._vel_saved, VELOCITY_STEP)
            mujoco.mj_fwdActuation(m, data)
            _velocity_slope(data.actuator_force, self._force_unit_dv, data.actuator_velocity, self._vel_saved,
                            VELOCITY_STEP, self.dforce_dvel)

        if self.horizon_s > 0.0:
            self._interval_map(data, self._views_of(data), columns)
        else:
            mujoco.mju_sparse2dense(self.moment, data.actuator_moment, data.moment_rownnz,
                                    data.moment_rowadr, data.moment_colind)
            np.multiply(self.moment, self.force_per_unit[:, None], out=self._rhs)
            self._frc[0] = (data.qfrc_passive - data.qfrc_bias + data.qfrc_applied + data.qfrc_constraint
                            + self.force_at_zero @ self.moment)
            mujoco.mj_solveM(m, data, self.qacc_per_unit, self._rhs)
            mujoco.mj_solveM(m, data, self._qacc0, self._frc)
            self.qacc0[:] = self._qacc0[0]
            if self._equality_rows(data):
                y = np.zeros((len(self._eq_jac), m.nv))
                mujoco.mj_solveM(m, data, y, self._eq_jac)
                self._project(data, y.T)

    def _linearize_interval(self, data: mujoco.MjData, columns: np.ndarray | None) -> None:
        """:meth:`linearize` over an interval where no ctrlrange excludes x = 0 or 1 (every shipped model):
        the same operations, fewer calls."""
        m, v = self.model, self._views_of(data)
        _save_and_fill(v.act, v.ctrl, self._act_saved, self._ctrl_saved, 0.0)
        mujoco.mj_fwdActuation(m, data)
        _keep_and_fill(v.actuator_force, self.force_at_zero, v.act, v.ctrl, 1.0)
        mujoco.mj_fwdActuation(m, data)
        _per_unit_and_restore(v.actuator_force, self.force_at_zero, self.force_per_unit, v.act, v.ctrl,
                              self._act_saved, self._ctrl_saved)
        mujoco.mj_fwdActuation(m, data)
        _velocity_probe(v.actuator_force, v.qfrc_passive, v.qfrc_bias, v.qfrc_actuator, v.actuator_velocity,
                        self._force_unit_dv, self._f_base, self._vel_saved, VELOCITY_STEP)
        mujoco.mj_fwdActuation(m, data)
        _velocity_slope(v.actuator_force, self._force_unit_dv, v.actuator_velocity, self._vel_saved, VELOCITY_STEP,
                        self.dforce_dvel)
        self._interval_map(data, v, columns)

    def _interval_map(self, data: mujoco.MjData, v: "_Views", columns: np.ndarray | None) -> None:
        """The map over the interval (module docstring), from the actuator probes already taken."""
        m = self.model
        mujoco.mju_sparse2dense(self.moment, v.actuator_moment, v.moment_rownnz, v.moment_rowadr, v.moment_colind)
        _constant_force(v.qfrc_passive, v.qfrc_bias, v.qfrc_applied, v.qfrc_constraint,
                        self.force_at_zero @ self.moment, self._frc[0])
        mujoco.mj_fullM(m, data, self.mass)
        self._stiffness(data, columns)
        n_eq = self._equality_rows(data)
        h = self.horizon_s
        # D's product and the solve are NumPy's and LAPACK's own calls (numba's bindings to them take
        # ~12 s to compile and ~0.5 s to load in every process, for ~10 us per interval)
        self.damping[:] = (self.moment.T * self.dforce_dvel) @ self.moment
        lhs = _interval_matrix(self.mass, self.damping, m.dof_damping, self.stiffness, h)
        b = self._solve_rhs
        _interval_rhs(self.moment, self.force_per_unit, self._frc[0], self.stiffness @ v.qvel, h, b)
        if n_eq:
            b = np.hstack([b, self._eq_jac.T])
        _, _, solved, info = _dgesv(lhs, b, overwrite_a=True)
        if info != 0:
            raise np.linalg.LinAlgError("singular interval mass matrix M - T D - T^2 K")
        self.qacc_per_unit[:] = solved[:, :m.nu].T
        self.qacc0[:] = solved[:, m.nu]
        if n_eq:
            self._project(data, solved[:, m.nu + 1:])

    def _equality_rows(self, data: mujoco.MjData) -> int:
        """The active equality constraints' Jacobian rows into ``_eq_jac`` (MuJoCo puts them first in
        the constraint arrays, ``ne`` of them); their number."""
        n_eq = int(data.ne)
        if n_eq == 0:
            return 0
        m = self.model
        if self._eq_jac.shape[0] != n_eq:
            self._eq_jac = np.zeros((n_eq, m.nv))
        if mujoco.mj_isSparse(m):
            full = np.zeros((int(data.nefc), m.nv))
            mujoco.mju_sparse2dense(full, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr, data.efc_J_colind)
            self._eq_jac[:] = full[:n_eq]
        else:
            self._eq_jac[:] = data.efc_J.reshape(-1, m.nv)[:n_eq]
        return n_eq

    def _project(self, data: mujoco.MjData, y: np.ndarray) -> None:
        """Make the map satisfy the equality constraints (module docstring): ``y`` = A^-1 J^T (nv x ne).
        The constraint force is solved for, not held: the last step's (``note_equality_force``, which
        ``qfrc_constraint`` holds) is taken out of the constant part first."""
        jac = self._eq_jac
        n_eq = len(jac)
        held = self._eq_force if len(self._eq_force) == n_eq else np.zeros(n_eq)
        self.qacc0 -= y @ held
        schur = jac @ y                                                   # J A^-1 J^T
        # lstsq: redundant constraints (two welds closing one loop) can make it singular
        per_unit = -np.linalg.lstsq(schur, jac @ self.qacc_per_unit.T, rcond=None)[0]        # ne x nu
        # MuJoCo's equalities are soft: the force it will apply is (J A^-1 J^T + R)^-1 (a_ref - J qacc_free),
        # R its regulariser (efc_R): the constant part follows the constraint's own compliance and
        # stabilisation. Through an actuator's column it acts as the exact, workless coupling it stands
        # for (OpenSim's CoordinateCouplerConstraint): with R there too, a QP whose other costs are high
        # (a root's residuals) would push against the coupling, bending it by degrees, to save them.
        soft = schur + np.diag(data.efc_R[:n_eq])
        constant = np.linalg.lstsq(soft, data.efc_aref[:n_eq] - jac @ self.qacc0, rcond=None)[0]
        self.qacc_per_unit += (y @ per_unit).T
        self.qacc0 += y @ constant

    def note_equality_force(self, data: mujoco.MjData) -> None:
        """Remember the equality constraints' force of ``data``'s last constraint solve (call right after
        ``mj_step2`` or ``mj_forward``, while the constraint arrays are that solve's): ``qfrc_constraint``
        still holds it at the next linearisation, which solves for it instead."""
        n_eq = int(data.ne)
        if n_eq or len(self._eq_force):
            self._eq_force = data.efc_force[:n_eq].copy()

    def _smooth_force(self, scratch: mujoco.MjData, out: np.ndarray, m: mujoco.MjModel | None = None) -> np.ndarray:
        self._position_forces(scratch, self.model if m is None else m)
        np.subtract(scratch.qfrc_passive, scratch.qfrc_bias, out=out)
        out += scratch.qfrc_actuator
        return out

    def _position_forces(self, scratch: mujoco.MjData, m: mujoco.MjModel) -> None:
        """The forces K differentiates, at ``scratch``'s state, into its qfrc_passive, qfrc_bias, qfrc_actuator."""
        if self._position_stage_light:
            mujoco.mj_kinematics(m, scratch)
            mujoco.mj_comPos(m, scratch)
            mujoco.mj_tendon(m, scratch)
            mujoco.mj_transmission(m, scratch)
        else:
            mujoco.mj_fwdPosition(m, scratch)
        mujoco.mj_fwdVelocity(m, scratch)
        mujoco.mj_fwdActuation(m, scratch)

    def _stiffness(self, data: mujoco.MjData, columns: np.ndarray | None) -> None:
        """K = d(qfrc_passive - qfrc_bias + qfrc_actuator)/dqpos at the current activations (forward
        differences; hinge and slide joints only, otherwise K = 0)."""
        if not self._simple_dofs:
            self.stiffness[:] = 0.0
            return
        if columns is None:
            on_reduced_columns, full_columns = self._k_split
        else:
            if len(columns) < len(self._k_dofs):
                self.stiffness[:] = 0.0
            on_reduced = self._on_reduced[columns]
            on_reduced_columns, full_columns = columns[on_reduced], columns[~on_reduced]
        if len(on_reduced_columns):
            r, s, v = self._reduced, self._reduced_data, self._reduced_views
            _copy_state(data.qpos, data.qvel, data.act, data.ctrl, v.qpos, v.qvel, v.act, v.ctrl)
            self._columns(data, s, self._smooth_force(s, self._reduced_base, r), on_reduced_columns, r)
        if len(full_columns):
            s, v = self._scratch, self._scratch_views
            _copy_state(data.qpos, data.qvel, data.act, data.ctrl, v.qpos, v.qvel, v.act, v.ctrl)
            # base: data's own forces, after mj_step1 (set in linearize)
            self._columns(data, s, self._f_base, full_columns, self.model)

    def _columns(self, data: mujoco.MjData, s: mujoco.MjData, base: np.ndarray, columns: np.ndarray,
                 m: mujoco.MjModel) -> None:
        v = self._scratch_views if s is self._scratch else self._reduced_views
        qpos, q, stiffness = v.qpos, data.qpos, self.stiffness
        for dof in columns:
            adr = self._dof_qposadr[dof]
            qpos[adr] += POSITION_STEP
            self._position_forces(s, m)
            _difference_column(v.qfrc_passive, v.qfrc_bias, v.qfrc_actuator, base, POSITION_STEP, stiffness, dof)
            qpos[adr] = q[adr]


class _Views(NamedTuple):
    """An MjData's arrays the linearisation uses."""

    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    actuator_force: np.ndarray
    actuator_velocity: np.ndarray
    qfrc_passive: np.ndarray
    qfrc_bias: np.ndarray
    qfrc_applied: np.ndarray
    qfrc_constraint: np.ndarray
    qfrc_actuator: np.ndarray
    actuator_moment: np.ndarray
    moment_rownnz: np.ndarray
    moment_rowadr: np.ndarray
    moment_colind: np.ndarray


@njit(cache=True)
def _save_and_fill(act, ctrl, act_saved, ctrl_saved, value) -> None:
    """Keep the activations and controls, then set every one to ``value``."""
    for i in range(act.shape[0]):
        act_saved[i] = act[i]
        act[i] = value
    for i in range(ctrl.shape[0]):
        ctrl_saved[i] = ctrl[i]
        ctrl[i] = value


@njit(cache=True)
def _keep_and_fill(force, kept, act, ctrl, value) -> None:
    """Keep the actuator forces; set every activation and control to ``value``."""
    for i in range(force.shape[0]):
        kept[i] = force[i]
    for i in range(act.shape[0]):
        act[i] = value
    for i in range(ctrl.shape[0]):
        ctrl[i] = value


@njit(cache=True)
def _per_unit_and_restore(force, at_zero, per_unit, act, ctrl, act_saved, ctrl_saved) -> None:
    """The force per unit x (force at 1 less force at 0); the activations and controls put back."""
    for i in range(force.shape[0]):
        per_unit[i] = force[i] - at_zero[i]
    for i in range(act.shape[0]):
        act[i] = act_saved[i]
    for i in range(ctrl.shape[0]):
        ctrl[i] = ctrl_saved[i]


@njit(cache=True)
def _copy_state(qpos, qvel, act, ctrl, qpos_to, qvel_to, act_to, ctrl_to) -> None:
    for i in range(qpos.shape[0]):
        qpos_to[i] = qpos[i]
    for i in range(qvel.shape[0]):
        qvel_to[i] = qvel[i]
    for i in range(act.shape[0]):
        act_to[i] = act[i]
    for i in range(ctrl.shape[0]):
        ctrl_to[i] = ctrl[i]


@njit(cache=True)
def _velocity_probe(force, passive, bias, qfrc_actuator, velocity, force_saved, base, velocity_saved, step) -> None:
    """Keep the actuator forces and velocities, K's base point (passive - bias + actuator) into ``base``,
    and move every actuator velocity by ``step``."""
    for i in range(force.shape[0]):
        force_saved[i] = force[i]
    for i in range(base.shape[0]):
        base[i] = (passive[i] - bias[i]) + qfrc_actuator[i]
    for i in range(velocity.shape[0]):
        velocity_saved[i] = velocity[i]
        velocity[i] = velocity[i] + step


@njit(cache=True)
def _velocity_slope(force, force_saved, velocity, velocity_saved, step, out) -> None:
    """d(force)/d(velocity) = (force - force_saved) / step into ``out``; the velocities put back."""
    for i in range(force.shape[0]):
        out[i] = (force[i] - force_saved[i]) / step
        velocity[i] = velocity_saved[i]


@njit(cache=True)
def _constant_force(passive, bias, applied, constraint, at_zero, out) -> None:
    """passive - bias + applied + constraint + R^T b (``at_zero``: R^T times the actuator forces at x = 0,
    NumPy's product: for one dof its vector product is not numba's), in NumPy's order."""
    for i in range(out.shape[0]):
        out[i] = (((passive[i] - bias[i]) + applied[i]) + constraint[i]) + at_zero[i]


@njit(cache=True)
def _interval_matrix(mass, damping, dof_damping, stiffness, h):
    """A = M - T D - T^2 K, D's diagonal less the joints' damping first (in ``damping``), NumPy's
    operations in their order; a new array (LAPACK's solve overwrites it)."""
    n = mass.shape[0]
    hh = h * h
    for i in range(n):
        damping[i, i] = damping[i, i] - dof_damping[i]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = (mass[i, j] - h * damping[i, j]) - hh * stiffness[i, j]
    return out


@njit(cache=True)
def _interval_rhs(moment, force_per_unit, constant, stiffness_velocity, h, b) -> None:
    """The interval map's right-hand sides into ``b``: column i < nu is R^T g_i (actuator i's force per
    unit x), the last the constant force plus T K v (``constant`` updated with it)."""
    nu, nv = moment.shape
    for i in range(nv):
        constant[i] = constant[i] + h * stiffness_velocity[i]
        for a in range(nu):
            b[i, a] = moment[a, i] * force_per_unit[a]
        b[i, nu] = constant[i]


@njit(cache=True)
def _difference_column(passive, bias, actuator, base, step, stiffness, dof) -> None:
    """K's column ``dof``: ((passive - bias + actuator) - base) / step, NumPy's operations in its order."""
    for i in range(base.shape[0]):
        f = passive[i] - bias[i]
        f = f + actuator[i]
        f = f - base[i]
        stiffness[i, dof] = f / step


def tendons_crossing(model: mujoco.MjModel, dofs) -> np.ndarray:
    """Per tendon: True where its length can depend on one of ``dofs``.

    Derived from the kinematic tree, which every MuJoCo release defines the same way: a fixed
    tendon's length is a sum over its joints, so it depends on their dofs only; a spatial tendon's
    length is a function of the world positions of its path's sites and wrapping geoms (and side
    sites), and a point on body b moves with every dof on the chain from the world to b. So a spatial
    tendon crosses the union of its path bodies' ancestor dofs. This is conservative (a tendon whose
    sites all lie on one body still "crosses" the dofs above that body, as its Jacobian's structural
    sparsity does in MuJoCo 4.0), never optimistic: a tendon reported as crossing none of ``dofs`` has
    a length, and moment arms, independent of those dofs' positions. (MuJoCo's own structural sparsity
    of the tendon Jacobian, ``ten_J_colind``, changed meaning in 4.1 and is not read here.)"""
    wanted = np.zeros(model.nv, dtype=bool)
    wanted[np.asarray(dofs, int)] = True
    ancestors = _ancestor_dofs(model)
    crossing = np.zeros(model.ntendon, dtype=bool)
    for i in range(model.ntendon):
        adr, num = int(model.tendon_adr[i]), int(model.tendon_num[i])
        spans = np.zeros(model.nv, dtype=bool)
        for w in range(adr, adr + num):
            kind, obj = int(model.wrap_type[w]), int(model.wrap_objid[w])
            if kind == int(mujoco.mjtWrap.mjWRAP_JOINT):
                j = obj
                spans[model.jnt_dofadr[j]:model.jnt_dofadr[j] + _joint_dofs(model.jnt_type[j])] = True
            elif kind == int(mujoco.mjtWrap.mjWRAP_SITE):
                spans |= ancestors[model.site_bodyid[obj]]
            elif kind not in _NO_OBJECT and obj >= 0:     # a wrapping geom (sphere, cylinder, ...)
                spans |= ancestors[model.geom_bodyid[obj]]
                side = int(round(model.wrap_prm[w]))     # its side site, -1 where none
                if 0 <= side < model.nsite:
                    spans |= ancestors[model.site_bodyid[side]]
        crossing[i] = bool((spans & wanted).any())
    return crossing


_NO_OBJECT = (int(mujoco.mjtWrap.mjWRAP_NONE), int(mujoco.mjtWrap.mjWRAP_PULLEY))


def _joint_dofs(joint_type: int) -> int:
    return {int(mujoco.mjtJoint.mjJNT_FREE): 6, int(mujoco.mjtJoint.mjJNT_BALL): 3}.get(int(joint_type), 1)


def _ancestor_dofs(model: mujoco.MjModel) -> np.ndarray:
    """(nbody, nv) bool: row b marks every dof on the chain from the world to body b (b's own included)."""
    out = np.zeros((model.nbody, model.nv), dtype=bool)
    for b in range(1, model.nbody):           # parents come before their children in MuJoCo's body order
        out[b] = out[model.body_parentid[b]]
        adr, num = int(model.body_dofadr[b]), int(model.body_dofnum[b])
        if num > 0 and adr >= 0:
            out[b, adr:adr + num] = True
    return out


def without_tendons(model: mujoco.MjModel, dropped: np.ndarray) -> mujoco.MjModel:
    """A copy of ``model`` whose ``dropped`` tendons have no path (``tendon_num`` 0: MuJoCo gives them
    length 0 and a zero Jacobian row, and skips their wrapping). Every force of a dropped tendon, and of
    an actuator pulling it, is then constant in the dofs it does not cross: differences along those
    dofs are the full model's (to rounding), at the cost of the other tendons' paths only (MyoSuite's
    hand tracking the index: 7 of 39 tendons, mj_tendon 5.6 us instead of 33). Ids and addresses are
    the full model's."""
    reduced = copy.copy(model)
    reduced.tendon_num[np.asarray(dropped, bool)] = 0
    return reduced
