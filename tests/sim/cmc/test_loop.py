"""The CMC loop's feedback law against its closed form, and the reference it records."""

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model.plausibility import FLEXORS
from fingerexo_cli.names import FINGER_JOINTS
from fingerexo_cli.sim.cmc.loop import limit_torque, run_cmc
from fingerexo_cli.model.build import build_model
from fingerexo_cli.sim.reference import Reference, reference_from_spec
from fingerexo_cli.config.trial import TrialSpec
from tests.conftest import MODELS

HOLD = {"mcp": {"amplitude_deg": 0.0, "offset_deg": 30.0}, "pip": {"amplitude_deg": 0.0, "offset_deg": 40.0}}
DELTA_DEG = 3.0


def _held_trial(duration_s, design=None):
    spec = TrialSpec(trajectory={"duration_s": duration_s, "joints": HOLD,
                                 "coupled": {"dip": {"source": "pip", "ratio": 0.6666667}}}, design=design or {})
    built = build_model(spec)
    return built, reference_from_spec(built.trial.trajectory)


def _start_off(reference: Reference, joint: str, delta_rad: float) -> Reference:
    """The same reference, except that the trial starts ``delta_rad`` off it at ``joint`` (the loop reads
    the start state from the reference at t = 0, a scalar; everything else is evaluated on arrays)."""
    k = reference.joints.index(joint)

    def evaluate(t):
        q, qd, qdd = reference.evaluate(t)
        if np.ndim(t) == 0 and float(t) == 0.0:
            q = q.copy()
            q[k] += delta_rad
        return q, qd, qdd

    return Reference(reference.joints, evaluate)


def test_a_start_off_the_reference_decays_as_the_pd_law_prescribes():
    """With the paper's kp = 100 /s^2, kv = 20 /s the error obeys e'' + 20 e' + 100 e = 0: critically
    damped at 10 rad/s, e(t) = e0 (1 + 10 t) exp(-10 t) from rest: 0.74 e0 at 0.1 s, 0.20 e0 at 0.3 s,
    0.04 e0 at 0.5 s, never crossing zero. (Swapping kp and kv gives e'' + 100 e' + 20 e = 0: 0.94 e0 at
    0.3 s.) The 10 ms interval and the implicit prediction delay it slightly: the bounds allow that."""
    built, reference = _held_trial(0.6)
    traj = run_cmc(built, built.trial.cmc, _start_off(reference, "mcp", np.deg2rad(DELTA_DEG)), 0.6)
    assert traj.status == "ok", traj.reason
    k = traj.tracked.index("mcp")
    error = np.rad2deg(traj.qpos[:, traj.tracked_qpos[k]] - traj.q_ref[:, k]) / DELTA_DEG
    t = traj.time_s
    closed_form = (1 + 10 * t) * np.exp(-10 * t)
    at = {s: int(round(s / 0.01)) for s in (0.1, 0.3, 0.5)}
    assert abs(error[0] - 1.0) < 0.02
    assert 0.6 < error[at[0.1]] < 0.9
    assert 0.1 < error[at[0.3]] < 0.35 and error[at[0.5]] < 0.12
    assert error.min() > -0.05                                  # critically damped: no overshoot
    assert np.abs(error - closed_form).max() < 0.2


def test_the_recorded_reference_is_the_reference_at_each_samples_time():
    """q_ref[k] is the reference at t_k (not one interval ahead: the errors the PD law acts on are taken
    against it)."""
    spec = TrialSpec(trajectory={"duration_s": 0.3})
    built = build_model(spec)
    reference = reference_from_spec(built.trial.trajectory)
    traj = run_cmc(built, built.trial.cmc, reference, 0.3)
    q, _, _ = reference.evaluate(traj.time_s)
    columns = [reference.joints.index(j) for j in traj.tracked]
    np.testing.assert_allclose(traj.q_ref, q[:, columns], atol=1e-12)


def _ramp(reference: Reference, joint: str, speed_rad_s: float) -> Reference:
    """The same reference with ``joint`` moving at a constant speed from its value at t = 0."""
    k = reference.joints.index(joint)

    def evaluate(t):
        q, qd, qdd = (np.array(a, dtype=float) for a in reference.evaluate(t))
        q[..., k] = q[..., k] + speed_rad_s * np.asarray(t)
        qd[..., k] = speed_rad_s
        qdd[..., k] = 0.0
        return q, qd, qdd

    return Reference(reference.joints, evaluate)


RAMP_DEG_S = 60.0


def test_a_ramp_is_tracked_without_the_lead_of_errors_taken_one_interval_ahead():
    """On a ramp (qdd_ref = 0) the continuous PD law e'' + kv e' + kp e = 0 drives the error to zero; the
    loop, holding each interval's excitations for the interval, lags by about half an interval's travel
    (60 deg/s x 5 ms = 0.3 deg; measured -0.23 deg over 0.3-0.6 s). Errors taken against the reference one
    interval ahead (the bug the loop's docstring warns about) move the joint a whole interval's travel
    forward (0.6 deg): it would lead the ramp by about 0.37 deg."""
    built, reference = _held_trial(0.6)
    traj = run_cmc(built, built.trial.cmc, _ramp(reference, "mcp", np.deg2rad(RAMP_DEG_S)), 0.6)
    assert traj.status == "ok", traj.reason
    k = traj.tracked.index("mcp")
    error_deg = np.rad2deg(traj.qpos[:, traj.tracked_qpos[k]] - traj.q_ref[:, k])
    settled = error_deg[traj.time_s >= 0.3]
    lead_deg = RAMP_DEG_S * built.trial.cmc.interval_s
    assert -lead_deg < settled.mean() < 0.1 * lead_deg, f"settled error {settled.mean():+.3f} deg on the ramp"


def test_a_tracking_error_past_the_limit_ends_the_trial_as_infeasible_naming_the_joint():
    """Started 3 deg off at PIP with a 1 deg limit: infeasible at t = 0, the reason names PIP and the
    error; the trajectory is cut where it ended."""
    built, reference = _held_trial(0.3)
    cmc = built.trial.cmc.model_copy(update={"error_limit_deg": 1.0})
    traj = run_cmc(built, cmc, _start_off(reference, "pip", np.deg2rad(DELTA_DEG)), 0.3)
    assert traj.status == "infeasible"
    assert traj.reason == "tracking error 3.0 deg at pip exceeds 1 deg at t = 0.000 s", traj.reason
    assert traj.n == 0 and traj.t_end_s == 0.0


def test_excitation_bounds_hold_and_are_reported_where_they_bind():
    """FDSI held within [0.2, 0.3] (the paper's excitation-bound pathologies): every excitation in the
    bounds, and the bound flagged active exactly where the excitation sits on it."""
    built, reference = _held_trial(0.2)
    traj = run_cmc(built, built.trial.cmc, reference, 0.2, excitation_bounds={"FDSI": (0.2, 0.3)})
    assert traj.status == "ok", traj.reason
    fdsi = built.actuator_names.index("FDSI")
    u = traj.ctrl[:, fdsi]
    assert u.min() >= 0.2 - 1e-9 and u.max() <= 0.3 + 1e-9
    on_bound = (np.abs(u - 0.2) < 1e-9) | (np.abs(u - 0.3) < 1e-9)
    assert on_bound.any()
    np.testing.assert_array_equal(traj.bound_active[:, fdsi], on_bound)
    others = [i for i in built.muscle_ids if i != fdsi]
    assert not traj.bound_active[:, others].any()


def test_a_weight_equal_to_the_primary_threshold_makes_a_primary_joint():
    spec = TrialSpec(trajectory={"duration_s": 0.05}, cmc={"weights": {"mcp": 1.0, "pip": 1000.0, "dip": 0.5},
                                                           "primary_weight": 1.0})
    built = build_model(spec)
    traj = run_cmc(built, built.trial.cmc, reference_from_spec(built.trial.trajectory), 0.05)
    assert traj.primary == ["mcp", "pip"]
    np.testing.assert_array_equal(traj.tracked_dof, [built.joint_dof(j) for j in ("mcp", "pip", "dip")])


def test_weak_muscles_leave_the_reserves_at_their_bound_and_never_past_it():
    """Muscles at 2 % strength cannot hold the finger: the reserves (1 mN m optimal torque, bound 5 x) take
    what they can, up to and never past 5 mN m, and the finger falls away from the reference."""
    spec = TrialSpec(trajectory={"duration_s": 0.2}, cmc={"reserve_limit": 5.0, "error_limit_deg": 90.0},
                     muscles={m: {"f0_scale": 0.02} for m in ("FDSI", "FDPI", "EDCI", "EIP")},
                     exotendons=["TFD", "TFP", "TE"], device=None)
    built = build_model(spec.model_copy(update={"excitation_bounds": {e: (0.0, 0.0) for e in ("TFD", "TFP", "TE")}}))
    traj = run_cmc(built, built.trial.cmc, reference_from_spec(built.trial.trajectory), 0.2,
                   excitation_bounds=built.trial.excitation_bounds)
    torque = traj.actuator_force[:, built.reserve_ids] * built.model.actuator_gear[built.reserve_ids, 0]
    assert np.abs(torque).max() <= 5e-3 + 1e-9
    assert np.isclose(np.abs(torque).max(), 5e-3, rtol=1e-6)


def test_the_initial_equilibrium_starts_the_finger_at_rest():
    """Activations solved to hold the start posture: the held finger moves less than 0.5 deg over the first
    interval. From zero activations it falls: on the default patient PIP flexes 9 deg in 40 ms (the
    passive flexors of its extended wrist; the prior design fell 12.5 deg at DIP in 30 ms and left the
    10 deg guard), so the claim is the fall, more than 2 deg within the first 40 ms, or the guard."""
    built, reference = _held_trial(0.05)
    traj = run_cmc(built, built.trial.cmc, reference, 0.05)
    assert traj.status == "ok", traj.reason
    assert np.rad2deg(np.abs(traj.qpos[1, traj.tracked_qpos] - traj.qpos[0, traj.tracked_qpos])).max() < 0.5
    cold = run_cmc(built, built.trial.cmc.model_copy(update={"initial_equilibrium": False}), reference, 0.05)
    drift_deg = np.rad2deg(np.abs(cold.qpos[:, cold.tracked_qpos] - cold.qpos[0, cold.tracked_qpos])).max()
    assert cold.status == "infeasible" or drift_deg > 2.0, (cold.reason, drift_deg)
    assert cold.n == round(cold.t_end_s / 0.01)        # the intervals that finished are kept


def test_a_device_in_the_loop_commands_the_exotendons_and_logs_its_tensions():
    """A torque controller (0.02 N m flexion at MCP): the exotendons follow its command, not the QP; the
    loop logs one tension row per controller update (100 Hz over 0.1 s: 10 or 11)."""
    from fingerexo_cli.control import CONTROLLERS

    built, reference = _held_trial(0.1)
    device = CONTROLLERS["torque"](torque_Nm=(0.02, 0.0, 0.0), rate_hz=100.0)
    traj = run_cmc(built, built.trial.cmc, reference, 0.1, device=device)
    assert traj.status == "ok", traj.reason
    log = traj.extras["device_tension_N"]
    assert log.shape[1] == 3 and 10 <= log.shape[0] <= 11
    assert np.all(np.isfinite(log)) and log.max() > device.min_tension_N
    np.testing.assert_allclose(traj.extras["device_time_s"][:3], [0.0, 0.01, 0.02], atol=1e-9)


def test_the_recorded_activations_and_the_loops_own_accounting():
    """Per sample: a muscle's recorded activation is its activation state then; the active force pulls
    (MuJoCo sign <= 0) and vanishes with the activation. The loop's timings add up to its wall time and one
    QP at least is solved per interval (the initial equilibrium's besides)."""
    built, reference = _held_trial(0.1)
    traj = run_cmc(built, built.trial.cmc, reference, 0.1)
    m = built.model
    for i in built.muscle_ids:
        adr = m.actuator_actadr[i]
        if adr >= 0:
            np.testing.assert_array_equal(traj.activation[:, i], traj.act[:, adr])
    assert np.all(traj.active_force[:, built.muscle_ids] <= 0.0)
    assert np.all(traj.active_force[traj.activation == 0.0] == 0.0)
    timing = traj.extras["timing_s"]
    assert np.all(timing >= 0.0) and timing.sum() == pytest.approx(traj.wall_s, rel=1e-9)
    solved = int(traj.extras["qp_daqp_steps"]) + int(traj.extras["qp_osqp_steps"])
    assert solved >= traj.n
    assert 0 <= int(traj.extras["qp_suboptimal_steps"]) <= traj.n


def test_a_device_commands_the_whole_cable_tension_its_pretension_included():
    """Where the exotendons are musculotendon units with passive force (a cable pretension: here the
    default with exotendon_fpmax 0.52, what the pretension-fitted calibration found; the default's
    cables have none): the device's tension is the cable's whole
    tension, so the activation it commands adds only what the pretension lacks, and the cable it wants at
    its floor carries the pretension alone. A zero-torque device on the held finger (MCP 30, PIP 40 deg; the delivered
    tension checked after the 10 ms actuator lag has settled): each cable within 2 % of the commanded
    tension, where a command taken for the active part alone overshoots by the pretension."""
    from fingerexo_cli.control import CONTROLLERS

    built, reference = _held_trial(0.1, design={"exotendon_fpmax": 0.52})
    assert built.model.actuator_gainprm[built.exotendon_ids[0], 0] > 0    # a muscle-type cable
    device = CONTROLLERS["torque"](torque_Nm=(0.0, 0.0, 0.0), ki=0.0, rate_hz=100.0)
    traj = run_cmc(built, built.trial.cmc, reference, 0.1, device=device)
    assert traj.status == "ok", traj.reason
    commanded = traj.extras["device_tension_N"][-2]          # held from t = 0.08 s on
    delivered = -traj.actuator_force[-1, built.exotendon_ids]
    passive = delivered - (-traj.active_force[-1, built.exotendon_ids])
    assert passive.max() > 2.0        # the cables do carry a pretension, above the 0.5 N floor (TFD 3.2 N here)
    np.testing.assert_allclose(delivered, commanded, rtol=0.02)


@pytest.mark.parametrize("path", ["finger.xml", "finger_exo.xml"])
def test_limit_torque_is_the_constraint_force_of_the_stops(path):
    """With only joint limits in the model's constraints, the stops' generalised force is MuJoCo's
    whole constraint force (conservation), it pushes back into the range (sign), and it is zero inside."""
    model = mujoco.MjModel.from_xml_path(str(MODELS / path))
    data = mujoco.MjData(model)
    for name in FLEXORS:
        data.ctrl[model.actuator(name).id] = 1.0
    out = np.zeros(model.nv)
    for _ in range(1500):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    assert data.nefc > 0 and np.all(data.efc_type[:data.nefc] == int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT))
    limit_torque(model, data, out)
    np.testing.assert_allclose(out, data.qfrc_constraint, rtol=1e-9, atol=1e-12)
    dofs = [model.jnt_dofadr[model.joint(j).id] for j in FINGER_JOINTS]
    assert np.all(out[dofs] < 0)                    # at the flexion stops: pushing towards extension
    mujoco.mj_resetData(model, data)
    for j, angle in zip(FINGER_JOINTS, (20.0, 30.0, 20.0)):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = np.deg2rad(angle)
    mujoco.mj_forward(model, data)
    assert not limit_torque(model, data, out).any()
