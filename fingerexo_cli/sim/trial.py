"""One trial end to end: spec -> model -> CMC -> replayed quantities -> metrics and series.

Numerical failures are data (status ``infeasible`` or ``error`` with a reason); input errors
(:class:`FingerexoError`) propagate so the CLI can report them.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass, field

import mujoco
import numpy as np

from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.control import CONTROLLERS
from fingerexo_cli.errors import FingerexoError, SpecError
from fingerexo_cli.model.build import RESIDUAL_PREFIX, BuiltModel, build_model
from fingerexo_cli.model.hosted import role_aliases
from fingerexo_cli.model.plausibility import plausibility_metrics
from fingerexo_cli.names import TrialStatus
from fingerexo_cli.sim.cmc.loop import Trajectory, run_cmc
from fingerexo_cli.sim.cmc.reactions import replay_reactions
from fingerexo_cli.sim.metrics import compute_metrics, device_metrics, effort_metrics
from fingerexo_cli.sim.reference import reference_from_spec


@dataclass
class TrialResult:
    metrics: dict[str, float | str]
    series: dict[str, np.ndarray] = field(default_factory=dict)
    attrs: dict[str, list[str]] = field(default_factory=dict)
    spec: TrialSpec | None = None            # the spec as run: its defaults fitted to the model
    roles: dict | None = None                # a host's finger: its names in the host's (model.hosted)


def reaction_joints(built: BuiltModel, traj: Trajectory) -> list[str]:
    return [j for j in traj.primary if j in built.joint_names]


def run_trial(spec: TrialSpec, source: str = "spec", want_series: bool = True) -> TrialResult:
    """Run one CMC trial end to end: build the model, track the reference, replay the joint reactions,
    compute the metrics (Eqs. 4-9).

    Parameters
    ----------
    spec : TrialSpec
        The trial (from :func:`load_trial`, or ``TrialSpec(...)``).
    source : str, default ``"spec"``
        Where the spec came from, for error messages.
    want_series : bool, default True
        Keep the time series (angles, excitations, activations, forces, reactions); ``False`` keeps only
        the metrics (what a sweep with ``series: none`` stores).

    Returns
    -------
    TrialResult
        ``metrics`` (``status`` ok / infeasible / reserve_limited / residual_limited, ``reason``,
        ``finger_angle_error_deg``, ``joint_reaction_N``, ``mean_force_N_<actuator>``, ``rms_deg_<joint>``,
        ``wall_s``, ...), ``series`` (arrays keyed by dataset, SI units), ``attrs`` (their column names) and
        ``spec`` (the spec as run). A numerical failure is a status with its reason, not an exception.

    Raises
    ------
    ModelError
        The model cannot be built for this spec (see :func:`build_model`).
    SolverError
        The named QP solver is not installed.

    Examples
    --------
    >>> from fingerexo_cli import load_trial, run_trial
    >>> result = run_trial(load_trial("configs/healthy.yaml", ["trajectory.duration_s=1"]))
    >>> result.metrics["status"], round(result.metrics["rms_deg_mcp"], 1)
    ('ok', 0.3)
    """
    built = build_model(spec, source=source)
    spec = built.trial
    reference = reference_from_spec(spec.trajectory)
    device = make_device(spec)
    traj = run_cmc(built, spec.cmc, reference, spec.trajectory.duration_s, spec.excitation_bounds, device=device)
    metrics: dict[str, float | str] = {"status": traj.status, "reason": traj.reason}
    try:
        joints = reaction_joints(built, traj)
        replayed = replay_reactions(built, traj, joints)
        metrics.update(compute_metrics(built, traj, replayed, joints))
        metrics.update(effort_metrics(built, traj, replayed))
        metrics.update(device_metrics(traj))
    except FingerexoError:
        raise
    except Exception as exc:  # a numerical failure in post-processing is a result, not a crash
        metrics.update(status="error", reason=f"metrics failed: {exc!r}; {traceback.format_exc(limit=1)}")
        replayed, joints = {}, []
    if spec.plausibility:
        metrics.update(plausibility_metrics(built.model))
    metrics.update(sim_s=float(traj.t_end_s), wall_s=float(traj.wall_s), build_s=float(built.build_s),
                   qp_suboptimal_steps=int(traj.extras.get("qp_suboptimal_steps", 0)))
    metrics.update(honest_status(metrics, spec.cmc.max_reserve_ratio, spec.cmc.max_residual_ratio))
    if built.roles:                   # a host's finger: its metrics under the finger's names as well
        metrics = role_aliases(metrics, built.roles)
    result = TrialResult(metrics=metrics, spec=spec, roles=built.roles)
    if want_series:
        result.series, result.attrs = trial_series(built, traj, replayed, joints)
    return result


def honest_status(metrics: dict, max_reserve_ratio: float, max_residual_ratio: float = float("inf")) -> dict:
    """A trial that tracked only because its reserves did the work is ``reserve_limited``, not ``ok``: the
    reserve ratio (Eq.-3 reserves' peak torque over the peak net actuator torque at the reserved joints)
    above ``max_reserve_ratio``. One whose free root the residuals held with more than
    ``max_residual_ratio`` of its weight is ``residual_limited`` (the model's dynamics, or a missing
    external load such as the ground, disagree with the motion)."""
    if metrics.get("status") != TrialStatus.OK:
        return {}
    ratio = metrics.get("reserve_ratio", float("nan"))
    if ratio > max_reserve_ratio:
        return {"status": str(TrialStatus.RESERVE_LIMITED),
                "reason": f"the reserves carry {100 * ratio:.0f} % of the peak net joint torque (more than "
                          f"cmc.max_reserve_ratio = {max_reserve_ratio:g}): the actuators alone do not track"}
    residual = metrics.get("residual_ratio", float("nan"))
    if residual > max_residual_ratio:
        return {"status": str(TrialStatus.RESIDUAL_LIMITED),
                "reason": f"the residuals on the free root peak at {100 * residual:.0f} % of its weight (more than "
                          f"cmc.max_residual_ratio = {max_residual_ratio:g}): the root is held, not balanced"}
    return {}


def make_device(spec: TrialSpec):
    if spec.device is None:
        return None
    gains = {k: (tuple(v) if isinstance(v, list) else v) for k, v in spec.device.gains.items()}
    try:
        return CONTROLLERS[spec.device.controller](rate_hz=spec.device.rate_hz,
                                                    angle_sensor=spec.device.angle_sensor, **gains)
    except TypeError as exc:
        raise SpecError(f"field 'device.gains': {spec.device.controller}: {exc}") from None


def _muscle_ids(m: mujoco.MjModel, ids: np.ndarray) -> np.ndarray:
    """The MuJoCo muscles among actuators ``ids`` (gain type muscle, on a tendon)."""
    muscle = (m.actuator_gaintype[ids] == int(mujoco.mjtGain.mjGAIN_MUSCLE)) & (
        m.actuator_trntype[ids] == int(mujoco.mjtTrn.mjTRN_TENDON))
    return ids[muscle]


def fiber_length_m(m: mujoco.MjModel, ids: np.ndarray, actuator_length_m: np.ndarray) -> np.ndarray:
    """Fibre length of MuJoCo muscles, m, from their actuator length (gear x tendon length). MuJoCo's
    muscle has a rigid tendon: its optimal length is L0 = (lengthrange[1] - lengthrange[0]) /
    (range[1] - range[0]) and the normalised length range[0] + (length - lengthrange[0]) / L0, so the
    fibre length is that times L0 (MuJoCo documentation, "Muscles")."""
    lr = m.actuator_lengthrange[ids]
    rng = m.actuator_gainprm[ids, :2]
    l0 = (lr[:, 1] - lr[:, 0]) / (rng[:, 1] - rng[:, 0])
    return (rng[:, 0] + (actuator_length_m - lr[:, 0]) / l0) * l0


def trial_series(built: BuiltModel, traj: Trajectory, replayed: dict, joints: list[str]):
    """Time series for HDF5: time; q and q_ref per tracked joint; every hinge and slide joint's angle;
    excitation, activation, force per actuator; reserve torques; a free root's residual forces and
    moments; the range stops' torque per tracked joint; joint reaction forces; spring forces."""
    m = built.model
    muscles = built.muscle_ids
    names = [built.actuator_names[i] for i in muscles]
    turning = built.torque_actuated[muscles]
    pulling_ids, turning_ids = muscles[~turning], muscles[turning]
    series = {
        "time_s": traj.time_s,
        "q_rad": traj.qpos[:, traj.tracked_qpos],
        "q_ref_rad": traj.q_ref,
        "excitation": traj.ctrl[:, muscles],
        "activation": traj.activation[:, muscles],
        "force_N": built.output(traj.actuator_force, pulling_ids),
        "active_force_N": built.output(traj.active_force, pulling_ids),
        "reserve_torque_Nm": traj.actuator_force[:, built.reserve_ids] * m.actuator_gear[built.reserve_ids, 0],
        "limit_torque_Nm": traj.qfrc_limit[:, traj.tracked_dof],
    }
    attrs = {"q_rad": traj.tracked, "q_ref_rad": traj.tracked, "excitation": names, "activation": names,
             "force_N": [built.actuator_names[i] for i in pulling_ids],
             "active_force_N": [built.actuator_names[i] for i in pulling_ids],
             "reserve_torque_Nm": built.reserve_joint, "limit_torque_Nm": traj.tracked}
    one_angle = np.flatnonzero(m.jnt_type >= int(mujoco.mjtJoint.mjJNT_SLIDE))   # hinges and slides
    if one_angle.size:                        # every joint's angle, tracked or not (a hand's free fingers)
        series["joint_angle_rad"] = traj.qpos[:, m.jnt_qposadr[one_angle]]
        attrs["joint_angle_rad"] = [m.joint(int(j)).name for j in one_angle]
    if built.residual_ids.size:               # the free roots' residuals: world forces, body moments
        ids = built.residual_ids.reshape(-1, 6)
        values = traj.actuator_force[:, ids] * np.abs(m.actuator_gear[ids]).max(axis=2)
        labels = [built.actuator_names[i][len(RESIDUAL_PREFIX):] for i in built.residual_ids]
        series["residual_force_N"] = values[..., :3].reshape(traj.n, -1)
        series["residual_moment_Nm"] = values[..., 3:].reshape(traj.n, -1)
        attrs["residual_force_N"] = [x for k, x in enumerate(labels) if k % 6 < 3]
        attrs["residual_moment_Nm"] = [x for k, x in enumerate(labels) if k % 6 >= 3]
    if turning_ids.size:                      # joint actuators (motors): torque, N m
        series["torque_Nm"] = built.output(traj.actuator_force, turning_ids)
        attrs["torque_Nm"] = [built.actuator_names[i] for i in turning_ids]
    fibres = _muscle_ids(m, muscles)
    if fibres.size and replayed:
        lengths = replayed["tendon_length_m"][:, m.actuator_trnid[fibres, 0]] * m.actuator_gear[fibres, 0]
        series["fiber_length_m"] = fiber_length_m(m, fibres, lengths)
        attrs["fiber_length_m"] = [built.actuator_names[i] for i in fibres]
    if "final_qpos" in traj.extras:           # the state at the trial's end (t_end_s), one row
        series["final_time_s"] = np.array([traj.t_end_s])
        series["final_q_rad"] = traj.extras["final_qpos"][traj.tracked_qpos][None, :]
        if one_angle.size:
            series["final_joint_angle_rad"] = traj.extras["final_qpos"][m.jnt_qposadr[one_angle]][None, :]
            attrs["final_joint_angle_rad"] = attrs["joint_angle_rad"]
        series["final_activation"] = np.asarray(traj.extras["final_activation"])[None, :]
        attrs["final_q_rad"], attrs["final_activation"] = traj.tracked, names
        if fibres.size:
            series["final_fiber_length_m"] = fiber_length_m(m, fibres, traj.extras["final_actuator_length"][fibres])[None, :]
            attrs["final_fiber_length_m"] = attrs["fiber_length_m"]
    if replayed:
        series["joint_reaction_N"] = replayed["joint_reaction_N"]
        attrs["joint_reaction_N"] = joints
        springs = list(built.spring_tendon_ids)
        if springs:
            series["spring_force_N"] = replayed["tendon_tension_N"][:, [built.spring_tendon_ids[k] for k in springs]]
            attrs["spring_force_N"] = springs
    return series, attrs
