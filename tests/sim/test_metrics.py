"""compute_metrics on hand-built trajectories with answers worked out by hand (Eqs. 4-9, reserve ratio,
group averages, device sizing). The model only supplies names and indices; every number is set here."""

import warnings

import numpy as np
import pytest

from fingerexo_cli.sim.cmc.loop import Trajectory
from fingerexo_cli.sim.metrics import compute_metrics
from fingerexo_cli.model.build import build_model
from fingerexo_cli.config.trial import TrialSpec
from tests.conftest import MODELS

N = 4                                   # samples, 10 ms apart
JOINTS = ["mcp", "pip", "dip"]


def _trajectory(built, tracked):
    m = built.model
    qadr = np.array([built.joint_qpos(j) for j in tracked])
    traj = Trajectory(
        time_s=np.arange(N) * 0.01, qpos=np.zeros((N, m.nq)), qvel=np.zeros((N, m.nv)), act=np.zeros((N, m.na)),
        ctrl=np.zeros((N, m.nu)), actuator_force=np.zeros((N, m.nu)), active_force=np.zeros((N, m.nu)),
        activation=np.zeros((N, m.nu)), qfrc_actuator=np.zeros((N, m.nv)), qfrc_limit=np.zeros((N, m.nv)), qacc_error=np.zeros((N, len(tracked))),
        q_ref=np.zeros((N, len(tracked))), tracked=list(tracked),
        tracked_dof=np.array([built.joint_dof(j) for j in tracked]), tracked_qpos=qadr,
        primary=[j for j in tracked if j in JOINTS], bound_active=np.zeros((N, m.nu), dtype=bool))
    replayed = {"joint_reaction_N": np.zeros((N, 3, 3)), "tendon_tension_N": np.zeros((N, m.ntendon)),
                "tendon_length_m": np.zeros((N, m.ntendon)), "tendon_velocity_m_s": np.zeros((N, m.ntendon))}
    return traj, replayed


@pytest.fixture(scope="module")
def strapped():
    return build_model(TrialSpec())


def test_tracking_metrics_eq4_eq9(strapped):
    """Errors: MCP +1 deg always -> RMS 1; PIP +2, -2, +2, -2 -> RMS 2 (a mean would give 0); DIP 0 ->
    RMS 0. Eq. 4 averages the RMS values: (1 + 2 + 0) / 3 = 1 deg."""
    traj, replayed = _trajectory(strapped, JOINTS)
    ref = np.deg2rad(np.array([[10.0, 20.0, 5.0]] * N))
    traj.q_ref[:] = ref
    err = np.deg2rad(np.array([[1, 2, 0], [1, -2, 0], [1, 2, 0], [1, -2, 0]], dtype=float))
    traj.qpos[:, traj.tracked_qpos] = ref + err
    out = compute_metrics(strapped, traj, replayed, JOINTS)
    assert out["rms_deg_mcp"] == pytest.approx(1.0)
    assert out["rms_deg_pip"] == pytest.approx(2.0)
    assert out["rms_deg_dip"] == pytest.approx(0.0, abs=1e-12)
    assert out["finger_angle_error_deg"] == pytest.approx(1.0)
    assert out["worst_joint_rms_deg"] == pytest.approx(2.0)


def test_joint_reaction_eq6_is_the_mean_over_joints_of_the_rms_resultant(strapped):
    """MCP (3, 4, 0) N always: |F| = 5 -> RMS 5. PIP (0, 0, 1) and (0, 0, 3) alternating: RMS sqrt((1 + 9)/2)
    = sqrt(5). DIP 0. Eq. 6: (5 + sqrt 5 + 0) / 3; peaks 5, 3, 0."""
    traj, replayed = _trajectory(strapped, JOINTS)
    replayed["joint_reaction_N"][:, 0] = [3.0, 4.0, 0.0]
    replayed["joint_reaction_N"][0::2, 1] = [0.0, 0.0, 1.0]
    replayed["joint_reaction_N"][1::2, 1] = [0.0, 0.0, -3.0]
    out = compute_metrics(strapped, traj, replayed, JOINTS)
    assert out["rms_reaction_N_mcp"] == pytest.approx(5.0)
    assert out["rms_reaction_N_pip"] == pytest.approx(np.sqrt(5.0))
    assert out["joint_reaction_N"] == pytest.approx((5.0 + np.sqrt(5.0)) / 3.0)
    assert (out["peak_reaction_N_mcp"], out["peak_reaction_N_pip"]) == pytest.approx((5.0, 3.0))


def test_forces_excitations_and_their_group_averages_eq7_eq8(strapped):
    """MuJoCo's muscle force is negative when it pulls. FDSI -2, -4, +1, -2 N -> tensions 2, 4, 0 (a push
    counts 0), 2 -> mean 2, peak 4. TE -10 N always -> 10. Group means (Eq. 7): muscles (2 + 0 + 0 + 0) / 4 = 0.5,
    exotendons (0 + 0 + 10) / 3. Excitation of FDSI 0.1, 0.3, 0.1, 0.3 -> 0.2; muscles' mean 0.05."""
    traj, replayed = _trajectory(strapped, JOINTS)
    names = strapped.actuator_names
    fdsi, te = names.index("FDSI"), names.index("TE")
    traj.actuator_force[:, fdsi] = [-2.0, -4.0, 1.0, -2.0]
    traj.actuator_force[:, te] = -10.0
    traj.ctrl[:, fdsi] = [0.1, 0.3, 0.1, 0.3]
    out = compute_metrics(strapped, traj, replayed, JOINTS)
    assert out["mean_force_N_FDSI"] == pytest.approx(2.0)
    assert out["mean_force_N_TE"] == pytest.approx(10.0)
    assert out["mean_muscle_force_N"] == pytest.approx(0.5)
    assert out["mean_exotendon_force_N"] == pytest.approx(10.0 / 3.0)
    assert out["mean_excitation_FDSI"] == pytest.approx(0.2)
    assert out["mean_muscle_excitation"] == pytest.approx(0.05)
    assert out["peak_tension_N_TE"] == pytest.approx(10.0)
    # peaks: FDSI's largest tension 4 N (its push counts 0); the muscles' group peak is FDSI's, the others 0
    assert out["peak_force_N_FDSI"] == pytest.approx(4.0)
    assert out["peak_muscle_force_N"] == pytest.approx(4.0)
    assert out["peak_exotendon_force_N"] == pytest.approx(10.0)


def test_reserve_ratio_is_peak_reserve_over_peak_net_torque(strapped):
    """Reserve at MCP: control 2 x gear 0.001 N m = 0.002 N m at one sample; the net actuator torque at
    the reserved joints peaks at 0.04 N m (PIP): ratio 0.05."""
    traj, replayed = _trajectory(strapped, JOINTS)
    reserve = strapped.reserve_ids[strapped.reserve_joint.index("mcp")]
    traj.actuator_force[2, reserve] = 2.0
    traj.qfrc_actuator[1, strapped.joint_dof("pip")] = -0.04
    traj.qfrc_actuator[3, strapped.joint_dof("mcp")] = 0.01
    out = compute_metrics(strapped, traj, replayed, JOINTS)
    gear = strapped.model.actuator_gear[reserve, 0]
    assert gear == pytest.approx(0.001)
    assert out["reserve_ratio"] == pytest.approx(0.002 / 0.04)
    assert out["peak_reserve_Nm_mcp"] == pytest.approx(0.002)


def test_exo_angle_metric_eq5_is_the_root_mean_variance():
    """Rocking model: exo_prox 0, 2, 0, 2 deg (variance 1), exo_mid 0, 4, 0, 4 (variance 4), exo_dist
    constant (variance 0): sqrt((1 + 4 + 0) / 3). (Eq. 5 is a spread, not an RMS about zero: the constant
    exo_dist adds nothing.)"""
    built = build_model(TrialSpec(model=MODELS / "finger_exo_rocking.xml"))
    traj, replayed = _trajectory(built, JOINTS)
    for joint, values in (("exo_prox", [0, 2, 0, 2]), ("exo_mid", [0, 4, 0, 4]), ("exo_dist", [7, 7, 7, 7])):
        traj.qpos[:, built.joint_qpos(joint)] = np.deg2rad(values)
    out = compute_metrics(built, traj, replayed, JOINTS)
    assert out["exo_angle_metric_deg"] == pytest.approx(np.sqrt(5.0 / 3.0))


def test_exotendon_power_and_positive_work(strapped):
    """TE at 10 N shortening at 0.02 m/s for two samples and lengthening at 0.01 m/s for two: power
    = T x (-v) = +0.2, +0.2, -0.1, -0.1 W; positive work = (0.2 + 0.2) W x 0.01 s = 0.004 J; peak speed
    20 mm/s; excursion from the lengths 0.100, 0.099, 0.098, 0.099 m: 2 mm."""
    traj, replayed = _trajectory(strapped, JOINTS)
    te = strapped.actuator_names.index("TE")
    tendon = int(strapped.model.actuator_trnid[te, 0])
    traj.actuator_force[:, te] = -10.0
    replayed["tendon_velocity_m_s"][:, tendon] = [-0.02, -0.02, 0.01, 0.01]
    replayed["tendon_length_m"][:, tendon] = [0.100, 0.099, 0.098, 0.099]
    out = compute_metrics(strapped, traj, replayed, JOINTS)
    assert out["peak_power_W_TE"] == pytest.approx(0.2)
    assert out["work_J_TE"] == pytest.approx(0.004)
    assert out["peak_speed_mm_s_TE"] == pytest.approx(20.0)
    assert out["excursion_mm_TE"] == pytest.approx(2.0)


def test_active_force_activation_bounds_and_their_group_averages(strapped):
    """MuJoCo's active force is negative when pulling: FDSI -0.5, -1.5, -0.5, -1.5 N -> 1.0 N (below 1 N, so a
    floor at 1 would show); a push (+) counts 0. Activation of FDSI 0.2 -> 0.2, group mean 0.05; FDSI at its
    bound in 1 sample of 4 -> 0.25."""
    traj, replayed = _trajectory(strapped, JOINTS)
    names = strapped.actuator_names
    fdsi, fdpi = names.index("FDSI"), names.index("FDPI")
    traj.active_force[:, fdsi] = [-0.5, -1.5, -0.5, -1.5]
    traj.active_force[:, fdpi] = 2.0
    traj.activation[:, fdsi] = 0.2
    traj.bound_active[1, fdsi] = True
    out = compute_metrics(strapped, traj, replayed, JOINTS)
    assert out["mean_active_force_N_FDSI"] == pytest.approx(1.0)
    assert out["mean_active_force_N_FDPI"] == pytest.approx(0.0)
    assert out["mean_muscle_active_force_N"] == pytest.approx(0.25)
    assert out["mean_activation_FDSI"] == pytest.approx(0.2)
    assert out["mean_muscle_activation"] == pytest.approx(0.05)
    assert out["mean_exotendon_activation"] == pytest.approx(0.0)
    assert out["bound_active_frac_FDSI"] == pytest.approx(0.25)


def test_spring_peaks_and_a_cable_below_one_newton(strapped):
    """k3 tension 0.3, -0.8, 0.1, 0 N -> peak |force| 0.8 N. TFD (not the model's last tendon) pulls 0.5 N
    along a path 50 -> 53 mm: peak tension 0.5 N, excursion 3 mm."""
    traj, replayed = _trajectory(strapped, JOINTS)
    replayed["tendon_tension_N"][:, strapped.spring_tendon_ids["k3"]] = [0.3, -0.8, 0.1, 0.0]
    tfd = strapped.actuator_names.index("TFD")
    tendon = int(strapped.model.actuator_trnid[tfd, 0])
    assert tendon != strapped.model.ntendon - 1
    traj.actuator_force[:, tfd] = -0.5
    replayed["tendon_length_m"][:, tendon] = [0.050, 0.051, 0.053, 0.052]
    out = compute_metrics(strapped, traj, replayed, JOINTS)
    assert out["peak_spring_force_N_k3"] == pytest.approx(0.8)
    assert out["peak_tension_N_TFD"] == pytest.approx(0.5)
    assert out["excursion_mm_TFD"] == pytest.approx(3.0)


def _with_n(built, n):
    traj, replayed = _trajectory(built, JOINTS)
    for name in ("time_s", "qpos", "qvel", "act", "ctrl", "actuator_force", "active_force", "activation",
                 "qfrc_actuator", "qacc_error", "q_ref", "bound_active"):
        setattr(traj, name, getattr(traj, name)[:n])
    return traj, {k: v[:n] for k, v in replayed.items()}


def test_a_trial_that_failed_at_its_first_step_gives_nan_metrics_and_no_warning(strapped):
    """No samples: every metric is NaN (work is 0 J: nothing was done), computed without a NumPy warning."""
    traj, replayed = _with_n(strapped, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = compute_metrics(strapped, traj, replayed, JOINTS)
    assert out, "expected the metric names even without samples"
    for key, value in out.items():
        if key.startswith("work_J_"):
            assert value == 0.0, key
        else:
            assert np.isnan(value), key


def test_work_needs_two_samples(strapped):
    """One sample: no time step, no work (a default step would give T v x 1 s). Two samples 10 ms apart,
    TE 10 N shortening at 0.02 m/s: 0.2 W x 2 x 0.01 s = 0.004 J."""
    for n, work in ((1, 0.0), (2, 0.004)):
        traj, replayed = _with_n(strapped, n)
        te = strapped.actuator_names.index("TE")
        traj.actuator_force[:, te] = -10.0
        replayed["tendon_velocity_m_s"][:, int(strapped.model.actuator_trnid[te, 0])] = -0.02
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            out = compute_metrics(strapped, traj, replayed, JOINTS)
        assert out["work_J_TE"] == pytest.approx(work), n


def test_no_net_torque_and_no_reserves_give_an_undefined_reserve_ratio():
    built = build_model(TrialSpec())
    traj, replayed = _trajectory(built, JOINTS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isnan(compute_metrics(built, traj, replayed, JOINTS)["reserve_ratio"])
    unreserved = build_model(TrialSpec(cmc={"reserve_joints": []}))
    traj, replayed = _trajectory(unreserved, JOINTS)
    traj.qfrc_actuator[:, unreserved.joint_dof("mcp")] = 0.3
    assert np.isnan(compute_metrics(unreserved, traj, replayed, JOINTS)["reserve_ratio"])


def test_a_model_whose_actuators_are_all_the_devices_still_gets_the_exotendon_averages():
    built = build_model(TrialSpec(exotendons=["FDSI", "FDPI", "EDCI", "EIP", "TFD", "TFP", "TE"]))
    traj, replayed = _trajectory(built, JOINTS)
    traj.actuator_force[:, built.actuator_names.index("TE")] = -7.0
    out = compute_metrics(built, traj, replayed, JOINTS)
    assert "mean_muscle_force_N" not in out
    assert out["mean_exotendon_force_N"] == pytest.approx(1.0)


def test_without_tracked_finger_joints_the_finger_error_is_undefined(strapped):
    traj, replayed = _trajectory(strapped, JOINTS)
    traj.primary = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = compute_metrics(strapped, traj, replayed, JOINTS)
    assert np.isnan(out["finger_angle_error_deg"]) and out["rms_deg_mcp"] == 0.0


def test_an_empty_trial_on_the_rocking_model_has_an_undefined_exo_metric():
    built = build_model(TrialSpec(model=MODELS / "finger_exo_rocking.xml"))
    traj, replayed = _with_n(built, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = compute_metrics(built, traj, replayed, JOINTS)
    assert np.isnan(out["exo_angle_metric_deg"])
