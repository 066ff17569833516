"""Healthy-trial physics, determinism, time-step convergence, stiffness trends, generality."""

import numpy as np
import pytest

from fingerexo_cli.batch.plan import load_trial
from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.sim.trial import run_trial
from tests.conftest import CONFIGS, shared_path

EXOTENDONS = ("TFD", "TFP", "TE")
MUSCLES = ("FDSI", "FDPI", "EDCI", "EIP")


def _trial(path="healthy.yaml", overrides=()):
    return run_trial(load_trial(CONFIGS / path, list(overrides)), want_series=False).metrics


def test_healthy_trial_tracks_within_bounds(healthy_result):
    m = healthy_result.metrics
    assert m["status"] == "ok", m["reason"]
    for joint in ("mcp", "pip", "dip"):
        assert m[f"rms_deg_{joint}"] <= 2.5, joint        # paper's CMC: 2.20, 1.24, 0.55 deg
    assert m["reserve_ratio"] <= 0.1
    device = sum(m[f"mean_force_N_{n}"] for n in EXOTENDONS)
    muscles = sum(m[f"mean_force_N_{n}"] for n in MUSCLES)
    assert device > muscles, "the exotendons carry most of the force (paper §4.2.3)"
    # the metric is the time average of the positive tension the series holds (Eq. 7's f)
    names = healthy_result.attrs["force_N"]
    force = healthy_result.series["force_N"]
    for n in EXOTENDONS + MUSCLES:
        assert m[f"mean_force_N_{n}"] == pytest.approx(np.maximum(force[:, names.index(n)], 0.0).mean(), rel=1e-12), n


def test_healthy_series_are_finite_and_consistent(healthy_result):
    s = healthy_result.series
    n = len(s["time_s"])
    assert n == 400
    for key, value in s.items():
        assert np.all(np.isfinite(value)), key
        assert value.shape[0] == (1 if key.startswith("final_") else n), key   # final_*: the end state, one row
    assert s["final_time_s"][0] == 4.0 and s["final_q_rad"].shape == (1, 3)
    assert np.all(s["force_N"][:, :4] >= 0)      # muscles pull
    assert s["joint_reaction_N"].shape == (n, 3, 3)


def test_same_spec_twice_gives_identical_arrays():
    spec = load_trial(CONFIGS / "healthy.yaml", ["trajectory.duration_s=1.0"])
    a, b = run_trial(spec), run_trial(spec)
    for key in a.series:
        np.testing.assert_array_equal(a.series[key], b.series[key])
    for key, value in a.metrics.items():
        if key not in ("wall_s", "build_s"):
            assert value == b.metrics[key] or (value != value and b.metrics[key] != b.metrics[key]), key


def test_halving_the_time_step_changes_healthy_metrics_by_under_2_percent(healthy_result):
    fine = _trial(overrides=["cmc.timestep_s=0.0005"])
    coarse = healthy_result.metrics
    for key in ("joint_reaction_N", "mean_force_N_TE", "mean_force_N_TFD", "mean_force_N_FDSI",
                "mean_muscle_force_N", "mean_exotendon_force_N"):
        assert fine[key] == pytest.approx(coarse[key], rel=0.02), key
    # tracking errors are small numbers: compare them on the scale of the motion (75 deg)
    for joint in ("mcp", "pip", "dip"):
        assert abs(fine[f"rms_deg_{joint}"] - coarse[f"rms_deg_{joint}"]) < 0.02 * 75.0


LOW = ["k1=250", "k2=275", "k3=500", "k4=600"]
HIGH = ["k1=800", "k2=900", "k3=1000", "k4=1100"]


@pytest.fixture(scope="module")
def stiffness_pair():
    return _trial(overrides=LOW), _trial(overrides=HIGH)


def test_stiffer_springs_carry_more_force(stiffness_pair):
    low, high = stiffness_pair
    for k in ("k1", "k2", "k3", "k4"):
        assert high[f"peak_spring_force_N_{k}"] > low[f"peak_spring_force_N_{k}"], k


def test_both_stiffness_designs_track_to_the_end_within_the_guard(stiffness_pair):
    """Figs 10 and 12's designs both run to the end and track within 2.5 deg per joint. Whether tracking
    improves with stiffness is undetermined over the calibration ensemble (5 of 8 members): not asserted."""
    low, high = stiffness_pair
    assert low["status"] == high["status"] == "ok", (low["reason"], high["reason"])
    for m in (low, high):
        assert max(m[f"rms_deg_{j}"] for j in ("mcp", "pip", "dip")) <= 2.5


@pytest.mark.xfail(strict=True, reason="Fig 12 departs in every member of the ensemble (74.5 -> 74.4 N here): the "
                   "reactions are the cables' co-contraction over the extended wrist's passive flexors; the dorsal "
                   "springs pull towards extension as TE does and take over part of its tension")
def test_high_stiffness_raises_the_joint_reactions(stiffness_pair):
    low, high = stiffness_pair
    assert high["joint_reaction_N"] > low["joint_reaction_N"]


@pytest.mark.xfail(strict=True, reason="Fig 13 departs in every member (17.8 -> 17.5 N here). The dorsal springs, stretched "
                   "by flexion, pull towards extension as TE does: the high design raises k1 and k2 most (x3.2, x3.3), "
                   "which take over part of TE's work more than k3 and k4 add to TFD/TFP's")
def test_high_stiffness_raises_the_exotendon_force(stiffness_pair):
    low, high = stiffness_pair
    assert high["mean_exotendon_force_N"] > low["mean_exotendon_force_N"]


def test_zero_misalignment_removes_spring_forces_and_their_trends():
    low = _trial(overrides=LOW + ["misalignment_mm=0"])
    high = _trial(overrides=HIGH + ["misalignment_mm=0"])
    for k in ("k1", "k2", "k3", "k4"):
        assert low[f"peak_spring_force_N_{k}"] < 0.01 and high[f"peak_spring_force_N_{k}"] < 0.01
    for key in ("joint_reaction_N", "mean_force_N_TE", "mean_exotendon_force_N"):
        assert high[key] == pytest.approx(low[key], rel=0.01, abs=1e-3), key


def test_cmc_tracks_a_sinusoid_on_myosuite_finger():
    model = shared_path("external", "myofinger", "finger", "myofinger_v0.xml")
    spec = TrialSpec.model_validate({
        "model": str(model),
        "trajectory": {"duration_s": 4, "frequency_hz": 0.25, "coupled": {}, "held_deg": {"IFadb": 0},
                       "joints": {"IFmcp": {"amplitude_deg": 20, "offset_deg": 20},
                                  "IFpip": {"amplitude_deg": 20, "offset_deg": 25},
                                  "IFdip": {"amplitude_deg": 15, "offset_deg": 20}}},
        "cmc": {"weights": {"IFadb": 1000, "IFmcp": 1000, "IFpip": 1000, "IFdip": 1000}, "reserve_torque_Nm": 1.0},
        "exotendons": []})
    metrics = run_trial(spec, want_series=False).metrics
    assert metrics["status"] == "ok", metrics["reason"]
    for joint in ("IFmcp", "IFpip", "IFdip"):
        assert metrics[f"rms_deg_{joint}"] <= 2.0, joint
    assert metrics["reserve_ratio"] <= 0.1


def test_failed_tracking_is_a_status_not_an_exception():
    metrics = _trial(overrides=["cmc.error_limit_deg=0.01"])
    assert metrics["status"] == "infeasible"
    assert "tracking error" in metrics["reason"] and metrics["sim_s"] < 4.0


def test_fast_target_agrees_with_the_slow_target_at_the_papers_weights():
    """With w_fin = 1000 the slow target's acceleration error is ~1e-10 of the finger's accelerations,
    so Eq. (3) and the equality ("fast") target give the same trial. Over the first 2.5 s: at 2.67 s the
    equality-constrained QP of the calibrated model needs more than OSQP's 20000 iterations (the reserves'
    cost is 1e6 times the activations' there) and the fast trial stops as infeasible."""
    fast = _trial(overrides=["cmc.target=fast", "trajectory.duration_s=2.5"])
    slow = _trial(overrides=["trajectory.duration_s=2.5"])
    assert fast["status"] == "ok"
    for joint in ("mcp", "pip", "dip"):
        assert fast[f"rms_deg_{joint}"] == pytest.approx(slow[f"rms_deg_{joint}"], abs=0.05)
    assert fast["joint_reaction_N"] == pytest.approx(slow["joint_reaction_N"], rel=0.02)


def test_a_trial_the_reserves_tracked_is_reserve_limited_not_ok():
    """Muscles at 2 % strength and the device off: the finger is tracked only through the reserves (Eq. 3's
    residual actuators), so the trial is 'reserve_limited' with the share in the reason; the same trial
    with the threshold above that share is 'ok'."""
    overrides = ["trajectory.duration_s=0.3", "cmc.reserve_limit=100000", "cmc.error_limit_deg=90"] + [
        f"muscles.{m}.f0_scale=0.02" for m in ("FDSI", "FDPI", "EDCI", "EIP")] + [
        f"excitation_bounds.{e}=[0, 0]" for e in ("TFD", "TFP", "TE")]
    weak = run_trial(load_trial(CONFIGS / "healthy.yaml", overrides), want_series=False).metrics
    assert weak["status"] == "reserve_limited", weak["reason"]
    assert weak["reserve_ratio"] > 0.1 and f"{100 * weak['reserve_ratio']:.0f} %" in weak["reason"]
    lenient = run_trial(load_trial(CONFIGS / "healthy.yaml", overrides + [
        f"cmc.max_reserve_ratio={2 * weak['reserve_ratio']}"]), want_series=False).metrics
    assert lenient["status"] == "ok" and lenient["reserve_ratio"] == pytest.approx(weak["reserve_ratio"])


def test_the_healthy_motion_is_carried_by_the_actuators_not_the_stops(healthy_result):
    """The healthy reference stays inside every range: the stops carry (almost) none of it."""
    m = healthy_result.metrics
    assert m["limit_torque_share"] < 0.02 and m["max_past_range_deg"] < 1.0
    assert healthy_result.attrs["limit_torque_Nm"] == ["mcp", "pip", "dip"]
    assert healthy_result.series["limit_torque_Nm"].shape == healthy_result.series["q_rad"].shape


def test_a_reference_past_the_range_is_held_by_the_stop_and_says_so():
    """MCP asked to flex to 100 deg on a 90 deg joint: the stop holds it (within 5 deg of its range) and
    the metrics show the stop carrying a visible share of MCP's torque, where the healthy trial's is ~0."""
    past = _trial(overrides=["trajectory.duration_s=2.0", "trajectory.joints.mcp.amplitude_deg=50",
                             "cmc.error_limit_deg=45"])
    assert past["max_past_range_deg"] <= 5.0
    assert past["past_range_deg_mcp"] > 0.0
    assert past["limit_torque_share_mcp"] > 0.05


def _prior_design():
    from fingerexo_cli.model import anatomy as A

    return [f"design.{n}={v}" for n, v in A.Design().as_dict().items() if n in A.DESIGN_BOUNDS]


def test_plausibility_reports_where_the_finger_rests_relaxed_and_with_the_device_at_zero_command():
    """``plausibility: true`` adds the model's rest at zero controls (the device donned, at zero command)
    and the relaxed rest of its design's finger alone: angles inside the range; the finger alone of the
    shipped default is models/finger.xml, which rests flexed at every joint (the calibration's constraint);
    its relaxed PIP rests far more flexed than the prior design's (measured 63.5 against 24.3 deg: the
    calibrated wrist, 45 deg extended, stretches the flexors: tenodesis)."""
    import mujoco

    from fingerexo_cli.model.plausibility import hold
    from tests.conftest import MODELS

    shipped = _trial(overrides=["trajectory.duration_s=0.1", "plausibility=true"])
    prior = _trial(overrides=["trajectory.duration_s=0.1", "plausibility=true"] + _prior_design())
    for m in (shipped, prior):
        assert m["rest_past_range_deg"] <= 2.0 and m["relaxed_finger_past_range_deg"] <= 2.0
    finger = hold(mujoco.MjModel.from_xml_path(str(MODELS / "finger.xml")), {})
    np.testing.assert_allclose([shipped[f"relaxed_finger_deg_{j}"] for j in ("mcp", "pip", "dip")],
                               finger.final_deg, atol=1e-6)
    assert min(shipped[f"relaxed_finger_deg_{j}"] for j in ("mcp", "pip", "dip")) >= 5.0
    assert shipped["relaxed_finger_deg_pip"] > prior["relaxed_finger_deg_pip"] + 10.0
    assert "rest_deg_mcp" not in _trial(overrides=["trajectory.duration_s=0.1"])


def test_cocontraction_is_at_least_one_and_the_calibrated_finger_pulls_against_itself(healthy_result):
    """Gross actuator torque over net is >= 1 (the triangle inequality) at every joint; the calibrated
    default's healthy solution is a tug of war the prior design's is not (measured medians MCP 44 vs 6)."""
    m = healthy_result.metrics
    prior = _trial(overrides=_prior_design())
    for joint in ("mcp", "pip", "dip"):
        assert m[f"cocontraction_{joint}"] >= 1.0 and prior[f"cocontraction_{joint}"] >= 1.0
    assert m["cocontraction_mcp"] > 3.0 * prior["cocontraction_mcp"]
