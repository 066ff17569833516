"""Quantities recomputed from a trajectory's states (outside the timed CMC loop).

Joint reaction forces (Eq. 6): the force the parent exerts on a joint's distal subtree, MuJoCo's
``cfrc_int`` (force part, world frame, from ``mj_rnePostConstraint``). In MuJoCo 4 it already holds the
tendons' pull on the bodies they pass (muscles, exotendons and the springs k1-k4), besides inertia and
gravity: at the same accelerations, 89 N of FDPI tension changes the distal phalanx's ``cfrc_int`` by
89 N, and in a static pose each joint's ``cfrc_int`` equals the weight distal to it minus the pull of the
springs on that subtree computed by hand from their sites (``tests/sim/cmc/test_reactions.py``). (An earlier
version subtracted the tendon forces on the subtree again, counting every tendon twice.)

Tendon tension: -(actuator force x gear) for actuated tendons, k (L - L_rest) for springs. The tests check
the reactions against each tension's Cartesian pull on the bodies along its path, computed independently
(``tests/support/tendon_forces.py``).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from fingerexo_cli.sim.cmc.loop import Trajectory
from fingerexo_cli.model.build import BuiltModel


class TendonTensions:
    """Tension of every tendon (N): -(actuator force x gear) on actuated tendons plus the tendon's own
    spring, k (L - L_rest) outside MuJoCo's rest-length deadband [L_low, L_high] (one length when the
    MJCF gives one); 0 on fixed (joint) tendons."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        spatial = np.zeros(model.ntendon, dtype=bool)
        for t in range(model.ntendon):
            adr, num = model.tendon_adr[t], model.tendon_num[t]
            spatial[t] = num > 0 and int(model.wrap_type[adr]) != int(mujoco.mjtWrap.mjWRAP_JOINT)
        self.spatial = spatial
        self.actuator_on_tendon = [np.where((model.actuator_trntype == int(mujoco.mjtTrn.mjTRN_TENDON))
                                            & (model.actuator_trnid[:, 0] == t))[0] for t in range(model.ntendon)]
        # tendons pulled by one actuator (every one in the shipped models): one product each, taken together
        single = [t for t, acts in enumerate(self.actuator_on_tendon) if acts.size == 1]
        self._single_tendon = np.array(single, dtype=int)
        self._single_actuator = np.array([self.actuator_on_tendon[t][0] for t in single], dtype=int)
        self._single_gear = model.actuator_gear[self._single_actuator, 0].copy()
        self._several = [(t, acts) for t, acts in enumerate(self.actuator_on_tendon) if acts.size > 1]

    def tensions(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """Every tendon's tension at ``data``'s state (N), into ``out`` where given."""
        m = self.model
        tension = np.empty(m.ntendon) if out is None else out
        # MuJoCo's spring: a deadband [low, high]
        _spring_and_single_pulls(m.tendon_stiffness, m.tendon_lengthspring, data.ten_length, self._single_tendon,
                                 self._single_actuator, self._single_gear, data.actuator_force, tension)
        for t, acts in self._several:
            tension[t] -= float(data.actuator_force[acts] @ m.actuator_gear[acts, 0])
        tension[~self.spatial] = 0.0
        return tension


@njit(cache=True)
def _spring_and_single_pulls(stiffness, lengthspring, length, tendons, actuators, gear, force, out) -> None:
    """k (min(L - L_low, 0) + max(L - L_high, 0)) per tendon, less actuator force x gear on the tendons one
    actuator pulls: NumPy's operations in their order."""
    for t in range(out.shape[0]):
        below = length[t] - lengthspring[t, 0]
        above = length[t] - lengthspring[t, 1]
        below = below if (below < 0.0 or below != below) else 0.0
        above = above if (above > 0.0 or above != above) else 0.0
        out[t] = stiffness[t] * (below + above)
    for i in range(tendons.shape[0]):
        out[tendons[i]] = out[tendons[i]] - force[actuators[i]] * gear[i]


@njit(cache=True)
def _set_state(qpos_k, qvel_k, act_k, ctrl_k, qpos, qvel, act, ctrl) -> None:
    qpos[:] = qpos_k
    qvel[:] = qvel_k
    act[:] = act_k
    ctrl[:] = ctrl_k


@njit(cache=True)
def _sample(ten_length, ten_velocity, cfrc_int, body_ids, force, stiffness, lengthspring, single_tendon,
            single_actuator, single_gear, spatial, tension, length, velocity, reaction) -> None:
    """One sample's tendon tensions (:meth:`TendonTensions.tensions`, every tendon pulled by at most one
    actuator), lengths, velocities and the joints' reaction forces (``cfrc_int``'s force part)."""
    _spring_and_single_pulls(stiffness, lengthspring, ten_length, single_tendon, single_actuator, single_gear,
                             force, tension)
    for i in range(tension.shape[0]):
        if not spatial[i]:
            tension[i] = 0.0
        length[i] = ten_length[i]
        velocity[i] = ten_velocity[i]
    for j in range(body_ids.shape[0]):
        for c in range(3):
            reaction[j, c] = cfrc_int[body_ids[j], 3 + c]


@njit(cache=True)
def _gross_torque(moment, force, out) -> None:
    """Per dof, the sum over actuators of |moment arm x force|, added actuator by actuator (NumPy's order
    for a sum over the first axis)."""
    nu, nv = moment.shape
    for j in range(nv):
        total = abs(moment[0, j] * force[0]) if nu else 0.0
        for a in range(1, nu):
            total = total + abs(moment[a, j] * force[a])
        out[j] = total


def replay_reactions(built: BuiltModel, traj: Trajectory, joints: list[str]) -> dict[str, np.ndarray]:
    """Joint reaction forces (N, world frame) at ``joints``, tendon tensions and lengths, and the gross
    actuator torque per dof (sum over actuators of |moment arm x force|, N m), per sample."""
    m = built.model
    data = mujoco.MjData(m)
    tendon_tensions = TendonTensions(m)
    body_ids = [int(m.jnt_bodyid[m.joint(j).id]) for j in joints]
    n = traj.n
    reaction = np.zeros((n, len(joints), 3))
    tension = np.zeros((n, m.ntendon))
    length = np.zeros((n, m.ntendon))
    velocity = np.zeros((n, m.ntendon))
    gross = np.zeros((n, m.nv))
    moment = np.zeros((m.nu, m.nv))
    body_index = np.array(body_ids, dtype=np.int64)
    qpos, qvel, act, ctrl = data.qpos, data.qvel, data.act, data.ctrl      # views, fixed for the MjData
    ten_length, ten_velocity, cfrc_int, force = data.ten_length, data.ten_velocity, data.cfrc_int, data.actuator_force
    rownnz, rowadr, colind, sparse_moment = data.moment_rownnz, data.moment_rowadr, data.moment_colind, data.actuator_moment
    t = tendon_tensions
    one_pass = not t._several
    for k in range(n):
        _set_state(traj.qpos[k], traj.qvel[k], traj.act[k], traj.ctrl[k], qpos, qvel, act, ctrl)
        mujoco.mj_forward(m, data)
        mujoco.mj_rnePostConstraint(m, data)
        if one_pass:
            _sample(ten_length, ten_velocity, cfrc_int, body_index, force, m.tendon_stiffness, m.tendon_lengthspring,
                    t._single_tendon, t._single_actuator, t._single_gear, t.spatial, tension[k], length[k], velocity[k],
                    reaction[k])
        else:
            t.tensions(data, out=tension[k])
            length[k] = ten_length
            velocity[k] = ten_velocity
            reaction[k] = cfrc_int[body_ids, 3:6]
        mujoco.mju_sparse2dense(moment, sparse_moment, rownnz, rowadr, colind)
        _gross_torque(moment, force, gross[k])
    return {"joint_reaction_N": reaction, "tendon_tension_N": tension, "tendon_length_m": length,
            "tendon_velocity_m_s": velocity, "gross_actuator_torque_Nm": gross}
