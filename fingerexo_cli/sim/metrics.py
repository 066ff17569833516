"""Trajectory -> metrics (Agarwal et al. 2016, Eqs. 4-9) and device sizing. Pure NumPy.

* Eq. 4 ``primary_angle_error_deg``: mean over the primary tracked joints (the finger's) of the RMS
  tracking error; ``finger_angle_error_deg`` the same value under the paper's name;
* Eq. 5 ``exo_angle_metric_deg``: sqrt(mean over exo joints of var(theta_e));
* Eq. 6 ``joint_reaction_N``: mean over finger joints of the RMS resultant joint reaction force;
* Eq. 9 ``rms_deg_<joint>``: RMS tracking error per tracked joint; ``worst_joint_rms_deg`` the largest of
  them over the finger joints (Eq. 4's mean can hide one joint on a many-joint model);
* inputs to Eqs. 7-8: ``mean_force_N_<act>`` (tension >= 0), ``peak_force_N_<act>``, ``mean_active_force_N_<act>``,
  ``mean_excitation_<act>``, ``mean_activation_<act>``;
* group averages (Eq. 7/8 over the four muscles, and over the three exotendons): ``mean_muscle_force_N``,
  ``mean_exotendon_force_N``, ``mean_{muscle,exotendon}_{active_force_N,excitation,activation}``, and
  ``peak_{muscle,exotendon}_force_N`` (the largest peak tension in the group);
* ``reserve_ratio``: peak reserve torque / peak net actuator torque over the reserved joints;
* a free-floating root (:func:`residual_metrics`): ``peak_residual_force_N``, ``rms_residual_force_N``,
  ``peak_residual_moment_Nm``, ``residual_ratio`` = peak residual force / the root subtree's weight (Hicks
  et al. 2015: under 0.05), and how far the root drifted from the pose it is held at (``root_drift_mm``,
  ``root_drift_deg``);
* device sizing per exotendon: peak tension, excursion, peak speed, peak power, positive work;
* ``peak_spring_force_N_<k>``: peak |spring force| of k1-k4;
* ``bound_active_frac_<act>``: fraction of time an excitation bound other than [0, 1] binds;
* ``cocontraction_<joint>``: median gross / net actuator torque (1: no actuator pulls against another);
* range stops, per summarised joint: ``limit_torque_share_<joint>`` = sum |tau_stop| / sum (|tau_stop| +
  |tau_actuators|) over the trial (0: the actuators carried the motion; near 1: a stop held the joint),
  ``past_range_deg_<joint>`` the farthest the joint went past its range; ``limit_torque_share`` and
  ``max_past_range_deg`` the largest of them (a result held up by a stop is visible);
* :func:`effort_metrics`: the device's effort (exotendon work, peak power, mean total tension) and the
  patient's (mean excitation of the other muscles), :mod:`fingerexo_cli.control.measures`;
* :func:`device_metrics`: with a device controller, its mean commanded torque and mean stiffness.
"""

from __future__ import annotations

import mujoco
import numpy as np

from fingerexo_cli.control.measures import effort
from fingerexo_cli.model.build import BuiltModel
from fingerexo_cli.names import EXO_JOINTS
from fingerexo_cli.sim.cmc.loop import Trajectory


def _rms(x: np.ndarray, axis=0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis)) if len(x) else np.full(np.shape(x)[1:], np.nan)


def compute_metrics(built: BuiltModel, traj: Trajectory, replayed: dict[str, np.ndarray],
                    reaction_joints: list[str]) -> dict[str, float]:
    m = built.model
    out: dict[str, float] = {}
    err_deg = np.rad2deg(traj.qpos[:, traj.tracked_qpos] - traj.q_ref)
    rms = _rms(err_deg)
    for j, value in zip(traj.tracked, rms):
        out[f"rms_deg_{j}"] = float(value)
    named = built.trial.aggregate_joints if built.trial is not None else None
    summarised = [traj.tracked.index(j) for j in (traj.primary if named is None else named)]
    out["primary_angle_error_deg"] = float(np.mean(rms[summarised])) if summarised else float("nan")
    out["finger_angle_error_deg"] = out["primary_angle_error_deg"]      # Eq. 4's name, for the finger
    # the worst tracked joint: a mean over many joints (a hand's) can hide one that tracks badly
    out["worst_joint_rms_deg"] = float(np.max(rms[summarised])) if summarised else float("nan")

    out.update(limit_metrics(built, traj, [traj.tracked[i] for i in summarised]))
    if "gross_actuator_torque_Nm" in replayed:
        out.update(cocontraction_metrics(built, traj, replayed, [traj.tracked[i] for i in summarised]))

    exo = [j for j in EXO_JOINTS if j in built.joint_names]
    if exo:
        exo_deg = np.rad2deg(traj.qpos[:, [built.joint_qpos(j) for j in exo]])
        out["exo_angle_metric_deg"] = float(np.sqrt(np.mean(np.var(exo_deg, axis=0)))) if traj.n else float("nan")

    reaction = replayed["joint_reaction_N"]
    magnitude = np.linalg.norm(reaction, axis=2)
    out["joint_reaction_N"] = float(np.mean(_rms(magnitude))) if traj.n else float("nan")
    for j, value in zip(reaction_joints, _rms(magnitude)):
        out[f"rms_reaction_N_{j}"] = float(value)
        out[f"peak_reaction_N_{j}"] = float(magnitude[:, reaction_joints.index(j)].max()) if traj.n else float("nan")

    names = built.actuator_names
    torque_actuated = built.torque_actuated
    output = built.output(traj.actuator_force, np.arange(m.nu))       # N (tendons) or N m (joints)
    active_output = built.output(traj.active_force, np.arange(m.nu))
    for i in built.muscle_ids:
        name = names[i]
        if torque_actuated[i]:
            out[f"mean_torque_Nm_{name}"] = float(np.mean(np.abs(output[:, i]))) if traj.n else float("nan")
        else:
            out[f"mean_force_N_{name}"] = float(np.mean(np.maximum(output[:, i], 0.0))) if traj.n else float("nan")
            out[f"peak_force_N_{name}"] = float(np.maximum(output[:, i], 0.0).max()) if traj.n else float("nan")
            out[f"mean_active_force_N_{name}"] = (float(np.mean(np.maximum(active_output[:, i], 0.0))) if traj.n
                                                  else float("nan"))
        out[f"mean_excitation_{name}"] = float(np.mean(traj.ctrl[:, i])) if traj.n else float("nan")
        out[f"mean_activation_{name}"] = float(np.mean(traj.activation[:, i])) if traj.n else float("nan")
        out[f"bound_active_frac_{name}"] = float(np.mean(traj.bound_active[:, i])) if traj.n else float("nan")

    # Eqs. 7-8 averages over groups: the finger's muscles and the device's exotendons (paper §4.3).
    exotendons = set(int(i) for i in built.exotendon_ids)
    chosen = built.trial.aggregate_muscles if built.trial is not None else None
    groups = {"muscle": [i for i in built.muscle_ids if int(i) not in exotendons
                         and (chosen is None or names[i] in chosen)],
              "exotendon": [i for i in built.muscle_ids if int(i) in exotendons]}
    for group, ids in groups.items():
        if not ids:
            continue
        names_in = [names[i] for i in ids]
        pulling = [names[i] for i in ids if not torque_actuated[i]]
        turning = [names[i] for i in ids if torque_actuated[i]]
        if pulling:                       # forces and torques are averaged apart: N and N m do not mix
            out[f"mean_{group}_force_N"] = float(np.mean([out[f"mean_force_N_{n}"] for n in pulling]))
            out[f"mean_{group}_active_force_N"] = float(np.mean([out[f"mean_active_force_N_{n}"] for n in pulling]))
            out[f"peak_{group}_force_N"] = float(max(out[f"peak_force_N_{n}"] for n in pulling))
        if turning:
            out[f"mean_{group}_torque_Nm"] = float(np.mean([out[f"mean_torque_Nm_{n}"] for n in turning]))
        out[f"mean_{group}_excitation"] = float(np.mean([out[f"mean_excitation_{n}"] for n in names_in]))
        out[f"mean_{group}_activation"] = float(np.mean([out[f"mean_activation_{n}"] for n in names_in]))

    gear = m.actuator_gear[built.reserve_ids, 0]
    reserve_torque = traj.actuator_force[:, built.reserve_ids] * gear
    dofs = [built.joint_dof(j) for j in built.reserve_joint]
    net = traj.qfrc_actuator[:, dofs]
    peak_net = np.abs(net).max() if net.size else 0.0
    out["reserve_ratio"] = float(np.abs(reserve_torque).max() / peak_net) if peak_net > 0 else float("nan")
    for j, k in zip(built.reserve_joint, range(len(dofs))):
        out[f"peak_reserve_Nm_{j}"] = float(np.abs(reserve_torque[:, k]).max()) if traj.n else float("nan")

    if built.residual_ids.size:
        out.update(residual_metrics(built, traj))

    dt = np.diff(traj.time_s).mean() if traj.n > 1 else 0.0
    for i in built.exotendon_ids:
        name = names[i]
        power = device_power(built, traj, replayed, np.array([i]))[:, 0]
        if torque_actuated[i]:                # a joint motor: torque, angle and angular speed
            joint = int(m.actuator_trnid[i, 0])
            angle = np.rad2deg(traj.qpos[:, m.jnt_qposadr[joint]])
            speed = np.rad2deg(traj.qvel[:, m.jnt_dofadr[joint]])
            out[f"peak_torque_Nm_{name}"] = float(np.abs(output[:, i]).max()) if traj.n else float("nan")
            out[f"excursion_deg_{name}"] = float(angle.max() - angle.min()) if traj.n else float("nan")
            out[f"peak_speed_deg_s_{name}"] = float(np.abs(speed).max()) if traj.n else float("nan")
        else:                                 # a cable: tension, length and speed
            tid = int(m.actuator_trnid[i, 0])
            length = replayed["tendon_length_m"][:, tid]
            speed = replayed["tendon_velocity_m_s"][:, tid]
            out[f"peak_tension_N_{name}"] = float(np.maximum(output[:, i], 0.0).max()) if traj.n else float("nan")
            out[f"excursion_mm_{name}"] = float(1000 * (length.max() - length.min())) if traj.n else float("nan")
            out[f"peak_speed_mm_s_{name}"] = float(1000 * np.abs(speed).max()) if traj.n else float("nan")
        out[f"peak_power_W_{name}"] = float(power.max()) if traj.n else float("nan")
        out[f"work_J_{name}"] = float(np.sum(np.maximum(power, 0.0)) * dt)
    for name, tid in built.spring_tendon_ids.items():
        force = replayed["tendon_tension_N"][:, tid]
        out[f"peak_spring_force_N_{name}"] = float(np.abs(force).max()) if traj.n else float("nan")
    return out


def residual_metrics(built: BuiltModel, traj: Trajectory) -> dict[str, float]:
    """What the residuals on the free roots did (six per root: world forces, body moments), summed over
    the roots, and how far the roots drifted; the ratio is over the roots' subtree weight."""
    m = built.model
    ids = built.residual_ids.reshape(-1, 6)
    gear = np.abs(m.actuator_gear[ids]).max(axis=2)                     # roots x 6
    values = traj.actuator_force[:, ids] * gear                         # samples x roots x 6
    force = np.linalg.norm(values[..., :3].sum(axis=1), axis=-1)
    moment = np.linalg.norm(values[..., 3:].sum(axis=1), axis=-1)
    weight = sum(m.body_subtreemass[m.jnt_bodyid[m.joint(j).id]] for j in built.residual_joint) * np.linalg.norm(
        m.opt.gravity)
    out = {"peak_residual_force_N": float(force.max()) if traj.n else float("nan"),
           "rms_residual_force_N": float(_rms(force)) if traj.n else float("nan"),
           "peak_residual_moment_Nm": float(moment.max()) if traj.n else float("nan"),
           "residual_ratio": float(force.max() / weight) if traj.n and weight > 0 else float("nan")}
    drift = traj.extras.get("root_drift")
    if drift is not None and len(drift):
        out["root_drift_mm"] = float(1000 * drift[:, 0].max())
        out["root_drift_deg"] = float(np.rad2deg(drift[:, 1].max()))
    return out


def limit_metrics(built: BuiltModel, traj: Trajectory, joints: list[str]) -> dict[str, float]:
    """How much of each joint's motion its range stops carried, and how far past its range it went."""
    m = built.model
    out: dict[str, float] = {}
    shares, past = [], []
    for j in joints:
        jid = m.joint(j).id
        if not m.jnt_limited[jid] or m.jnt_type[jid] < int(mujoco.mjtJoint.mjJNT_SLIDE):
            continue
        dof, adr = built.joint_dof(j), built.joint_qpos(j)
        stop = np.abs(traj.qfrc_limit[:, dof]).sum()
        total = stop + np.abs(traj.qfrc_actuator[:, dof]).sum()
        lo, hi = m.jnt_range[jid]
        beyond = np.maximum(lo - traj.qpos[:, adr], traj.qpos[:, adr] - hi)
        out[f"limit_torque_share_{j}"] = (float(stop / total) if total > 0 else 0.0) if traj.n else float("nan")
        out[f"past_range_deg_{j}"] = float(np.rad2deg(max(beyond.max(), 0.0))) if traj.n else float("nan")
        shares.append(out[f"limit_torque_share_{j}"])
        past.append(out[f"past_range_deg_{j}"])
    if shares:
        out["limit_torque_share"] = float(np.max(shares))
        out["max_past_range_deg"] = float(np.max(past))
    return out


def cocontraction_metrics(built: BuiltModel, traj: Trajectory, replayed: dict, joints: list[str]) -> dict[str, float]:
    """Co-contraction per joint: the median over the trial of the gross actuator torque (sum over every
    actuator of |moment arm x force|) over the net one (|their sum|); 1 where the actuators all pull one
    way, large where they pull against each other (a tug of war). ``cocontraction`` is the largest."""
    out: dict[str, float] = {}
    values = []
    for j in joints:
        dof = built.joint_dof(j)
        gross = replayed["gross_actuator_torque_Nm"][:, dof]
        net = np.abs(traj.qfrc_actuator[:, dof])
        ratio = gross / np.maximum(net, 1e-12)
        out[f"cocontraction_{j}"] = float(np.median(ratio)) if traj.n else float("nan")
        values.append(out[f"cocontraction_{j}"])
    if values:
        out["cocontraction"] = float(np.max(values))
    return out


def average_change(impaired: dict[str, float], healthy: dict[str, float], prefix: str, names: list[str]) -> float:
    """Eq. 7 / Eq. 8: mean over ``names`` of (impaired - healthy) time-averages of ``prefix``<name>."""
    diffs = [impaired[f"{prefix}{n}"] - healthy[f"{prefix}{n}"] for n in names]
    return float(np.mean(diffs)) if diffs else float("nan")


def effort_metrics(built: BuiltModel, traj: Trajectory, replayed: dict) -> dict[str, float]:
    """Device effort (exotendon work, peak power, mean total tension; only where the model has a device)
    and the patient's (mean excitation of the muscles that are not the device's)."""
    exo = built.exotendon_ids
    patient = np.array([i for i in built.muscle_ids if i not in set(exo)], dtype=int)
    pulling = exo[~built.torque_actuated[exo]]
    out = effort(traj.time_s, device_power(built, traj, replayed, exo),
                 np.maximum(built.output(traj.actuator_force, pulling), 0.0),
                 traj.ctrl[:, patient] if patient.size else np.zeros((traj.n, 1)))
    if not exo.size:                  # no device: its work and tension are not 0, they are not defined
        out = {k: v for k, v in out.items() if not k.startswith("device_")}
    return out


def device_power(built: BuiltModel, traj: Trajectory, replayed: dict, ids: np.ndarray) -> np.ndarray:
    """Mechanical power the actuators ``ids`` deliver, W (rows: samples): a cable's tension (>= 0) times
    its shortening speed; a joint motor's torque times the joint's angular velocity."""
    m = built.model
    output = built.output(traj.actuator_force, ids)
    speed = np.zeros_like(output)
    for k, i in enumerate(ids):
        target = int(m.actuator_trnid[i, 0])
        if built.torque_actuated[i]:
            speed[:, k] = traj.qvel[:, m.jnt_dofadr[target]]
        else:
            output[:, k] = np.maximum(output[:, k], 0.0)
            speed[:, k] = -replayed["tendon_velocity_m_s"][:, target]
    return output * speed


def device_metrics(traj: Trajectory) -> dict[str, float]:
    """For a trial with a device controller: mean magnitude of the joint torque it commanded (N m, summed
    over the joints) and, for an adaptive controller, its mean stiffness (N m/rad, mean over joints)."""
    out: dict[str, float] = {}
    torque = traj.extras.get("device_torque_Nm")
    if torque is not None and np.size(torque):
        out["device_mean_torque_Nm"] = float(np.mean(np.abs(torque).sum(axis=1)))
    stiffness = traj.extras.get("device_stiffness_Nm_per_rad")
    if stiffness is not None and np.size(stiffness):
        out["device_mean_stiffness_Nm_per_rad"] = float(np.mean(stiffness))
    return out
