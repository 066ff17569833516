"""Quantities recomputed from a trajectory's states (outside the timed CMC loop).

Joint reaction forces (Eq. 6): MuJoCo applies tendon tensions as generalised forces, so its
``cfrc_int`` (the force from the parent on a body's subtree, from ``mj_rnePostConstraint``) holds only
the inertial and gravitational part. A musculotendon or spring pulls each body it passes with the
tension along its adjacent path segments; summed over a joint's distal subtree these are the forces
that load the joint, as in OpenSim's JointReaction analysis:

    F_joint = cfrc_int[body] (force part) - sum over bodies of the subtree of the tendon forces on them

Tendon tension: -(actuator force x gear) for actuated tendons, k (L - L_rest) for springs.
"""

from __future__ import annotations

import mujoco
import numpy as np

from fingerexo_cli.cmc.loop import Trajectory
from fingerexo_cli.model.build import BuiltModel


class TendonForces:
    """Cartesian forces that each spatial tendon's tension applies to the bodies along its path."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.site_bodies = []
        for t in range(model.ntendon):
            adr, num = model.tendon_adr[t], model.tendon_num[t]
            kinds = model.wrap_type[adr:adr + num]
            ids = model.wrap_objid[adr:adr + num]
            self.site_bodies.append([int(model.site_bodyid[i]) for k, i in zip(kinds, ids)
                                     if k == int(mujoco.mjtWrap.mjWRAP_SITE)])
        self.is_spatial = model.tendon_num > 0
        self.is_spatial &= np.array([int(model.wrap_type[model.tendon_adr[t]]) != int(mujoco.mjtWrap.mjWRAP_JOINT)
                                     for t in range(model.ntendon)], dtype=bool)
        self.actuator_on_tendon = [np.where((model.actuator_trntype == int(mujoco.mjtTrn.mjTRN_TENDON))
                                            & (model.actuator_trnid[:, 0] == t))[0] for t in range(model.ntendon)]

    def tensions(self, data: mujoco.MjData) -> np.ndarray:
        m = self.model
        tension = m.tendon_stiffness * (data.ten_length - m.tendon_lengthspring[:, 0])
        for t, acts in enumerate(self.actuator_on_tendon):
            if acts.size:
                tension[t] -= float(data.actuator_force[acts] @ m.actuator_gear[acts, 0])
        return tension

    def body_forces(self, data: mujoco.MjData, tension: np.ndarray) -> np.ndarray:
        forces = np.zeros((self.model.nbody, 3))
        points = data.wrap_xpos.reshape(-1, 3)
        objects = data.wrap_obj.ravel()
        for t in np.nonzero(self.is_spatial & (tension != 0.0))[0]:
            adr, num = data.ten_wrapadr[t], data.ten_wrapnum[t]
            sites = iter(self.site_bodies[t])
            bodies = []
            for obj in objects[adr:adr + num]:
                if obj == -1:
                    bodies.append(next(sites))
                elif obj >= 0:
                    bodies.append(int(self.model.geom_bodyid[obj]))
                else:
                    bodies.append(-1)     # pulley: the path is split here
            pts = points[adr:adr + num]
            for i in range(num - 1):
                if bodies[i] < 0 or bodies[i + 1] < 0 or bodies[i] == bodies[i + 1]:
                    continue
                seg = pts[i + 1] - pts[i]
                length = np.linalg.norm(seg)
                if length < 1e-12:
                    continue
                pull = tension[t] * seg / length
                forces[bodies[i]] += pull
                forces[bodies[i + 1]] -= pull
        return forces


def replay(built: BuiltModel, traj: Trajectory, joints: list[str]) -> dict[str, np.ndarray]:
    """Joint reaction forces (N, world frame) at ``joints``, tendon tensions and lengths, per sample."""
    m = built.model
    data = mujoco.MjData(m)
    tendon_forces = TendonForces(m)
    body_ids = [int(m.jnt_bodyid[m.joint(j).id]) for j in joints]
    subtree = np.zeros((len(body_ids), m.nbody), dtype=bool)
    for k, root in enumerate(body_ids):
        for b in range(m.nbody):
            node = b
            while node > 0 and node != root:
                node = m.body_parentid[node]
            subtree[k, b] = node == root
    n = traj.n
    reaction = np.zeros((n, len(joints), 3))
    tension = np.zeros((n, m.ntendon))
    length = np.zeros((n, m.ntendon))
    velocity = np.zeros((n, m.ntendon))
    for k in range(n):
        data.qpos[:] = traj.qpos[k]
        data.qvel[:] = traj.qvel[k]
        data.act[:] = traj.act[k]
        data.ctrl[:] = traj.ctrl[k]
        mujoco.mj_forward(m, data)
        mujoco.mj_rnePostConstraint(m, data)
        tension[k] = tendon_forces.tensions(data)
        length[k] = data.ten_length
        velocity[k] = data.ten_velocity
        body_force = tendon_forces.body_forces(data, tension[k])
        reaction[k] = data.cfrc_int[body_ids, 3:6] - subtree @ body_force
    return {"joint_reaction_N": reaction, "tendon_tension_N": tension, "tendon_length_m": length,
            "tendon_velocity_m_s": velocity}
