"""Device controllers in the CMC loop on the healthy trial (the paper's step 5: a device controller in the loop), with real simulations.

Setup shared by every test (physically honest, nothing tuned in the model):
* the paper's reference (MCP 0 -> 60 deg, PIP 0 -> 75 deg, DIP = 2/3 PIP at 0.25 Hz), the first 2 s:
  the extension-to-flexion half cycle;
* no reserve actuators: the patient's four muscles and the device are all there is;
* the device runs at 1 kHz (every simulation step) on the finger joint angles (a calibrated estimate)
  and its tension follows the command through the exotendon's own 10 ms activation dynamics.

Why the device is needed at all: near full extension this four-muscle finger cannot hold itself in the
exoskeleton even at full excitation. The flexors' passive force and the MCP joint's passive spring
flex the finger (0.075, 0.038, 0.009 N m at MCP, PIP, DIP at t = 0), and EDCI and EIP extend
MCP : PIP : DIP in a fixed ratio of about 1 : 0.69 : 0.28, where 1 : 0.51 : 0.12 is needed; no
combination of the four muscles within [0, 1] balances the finger at MCP 0-9 deg. With exotendons it is
feasible even at excitation <= 0.15.
"""

from __future__ import annotations

import pytest

from fingerexo_cli.model import anatomy as A
from fingerexo_cli.config.pathology import recovery
from fingerexo_cli.batch.plan import read_trial_dict, trial_from_dict
from fingerexo_cli.sim.trial import run_trial
from tests.conftest import CONFIGS

# Two virtual patients. The default (strapped) model as shipped, the plausible calibration ensemble's central
# member (models/ensemble_plausible.csv): a finger that rests flexed, cables without passive pretension; its
# flexors work passively in the healthy motion (the calibrated wrist, 45 deg extended, stretches them:
# FDSI's mean excitation 0.0004 for 7.1 N), so a weak or excitation-capped FDSI leaves nothing for an
# error-driven device to answer. The controllers' own behaviour (answering a deficit, adapting to
# recovery) is therefore tested on the strapped model's prior design values (anatomy.Design()), whose
# FDSI flexes actively; `python docs/device_table.py` measures the same trials on the default patient.
DURATION = ["trajectory.duration_s=2.0", "cmc.reserve_joints=[]"]
PRIOR = [f"design.{name}={value}" for name, value in A.Design().as_dict().items() if name in A.DESIGN_BOUNDS]
DEVICE = ["device.rate_hz=1000", "device.angle_sensor=finger"]
IMPEDANCE = DEVICE + ["device.controller=impedance", "device.gains.stiffness_Nm_per_rad=0.2"]
# Assist-as-needed starts from the impedance that tracks the healthy finger and may adapt up to 0.4 N m/rad
# (above that the device's lag against the finger's damping makes DIP oscillate). A patient at 15 %
# recovery leaves most of the work to the device, which moves only on error: tracking errors of 10-20 deg
# are the expected result there, not a failure, hence the wider error guard.
AAN = DEVICE + ["device.controller=assist_as_needed", "device.gains.stiffness_Nm_per_rad=0.2",
                "device.gains.max_stiffness_Nm_per_rad=0.4", "cmc.error_limit_deg=30"]


def _run(overrides, edit=None):
    path = CONFIGS / "healthy.yaml"
    data = read_trial_dict(path, DURATION + list(overrides))
    if edit is not None:
        data = edit(data).trial
    return run_trial(trial_from_dict(data, path, path.parent), want_series=False).metrics


@pytest.fixture(scope="module")
def impedance_healthy():
    return _run(IMPEDANCE)


@pytest.fixture(scope="module")
def impedance_prior():
    return _run(IMPEDANCE + PRIOR)


def test_impedance_control_with_a_healthy_finger_tracks_the_reference(impedance_healthy):
    m = impedance_healthy
    assert m["status"] == "ok", m["reason"]
    for joint in ("mcp", "pip", "dip"):          # measured: 1.36, 0.28, 0.23 deg
        assert m[f"rms_deg_{joint}"] <= 3.5, joint
    assert m["device_mean_tension_N"] > 1.5 + 0.5   # more than the 3 x 0.5 N floor: the device works (2.39 N)
    # The same device with zero stiffness leaves the finger to its muscles, which cannot hold the extended
    # posture (no combination balances it at MCP 0-9 deg): MCP falls behind. With MuJoCo's soft default
    # stops it left the 10 deg guard within 0.5 s; with the stiff stops and the joints' armature the fall
    # is slower and the trial stays inside the guard (measured MCP RMS 4.14 against 1.36 deg, no stop
    # carrying load), so the claim is the deficit, not the guard: MCP tracks at least twice as badly.
    transparent = _run(DEVICE + ["device.controller=impedance", "device.gains.stiffness_Nm_per_rad=0"])
    assert transparent["status"] == "infeasible" or transparent["rms_deg_mcp"] > 2.0 * m["rms_deg_mcp"]
    assert transparent["status"] != "ok" or transparent["limit_torque_share"] < 0.02


def test_weak_fdsi_a_patient_makes_up_for_leaves_the_impedance_devices_effort_about_unchanged(impedance_prior):
    """Halving FDSI's F0 while the patient still excites FDSI freely: the patient makes up for it (mean
    excitation 0.236 -> 0.245) and the error-driven device, which only answers tracking errors, works
    about as before (measured: mean tension 2.54 -> 2.42 N, positive work 0.0253 -> 0.0243 J, mean
    |torque| 0.0049 -> 0.0052 N m). An earlier QP step (approximate OSQP solves in a few intervals)
    measured +12 % tension here: these marginal trials (the device's 10 ms lag against the finger's
    damping) move by ~5 % with the QP's accuracy, so only changes well beyond that are claimed."""
    weak = _run(IMPEDANCE + PRIOR + ["muscles.FDSI.f0_scale=0.5"])
    assert weak["status"] == "ok", weak["reason"]
    assert weak["patient_mean_excitation"] > impedance_prior["patient_mean_excitation"]
    for metric in ("device_mean_tension_N", "device_work_J", "device_mean_torque_Nm"):
        assert weak[metric] == pytest.approx(impedance_prior[metric], rel=0.15), metric


def test_weak_fdsi_the_patient_cannot_compensate_leaves_a_deficit_the_impedance_device_works_against():
    """A patient who cannot make up for a weak FDSI by exciting it harder (FDSI excitation capped at
    0.15, as after a stroke; the healthy run uses 0.08 on average): halving FDSI's F0 leaves a flexion
    deficit that the impedance device at K = 0.2 N m/rad only partly fills, and the device works harder.
    Measured on the prior-design patient with stiff range stops and the joints' armature: device mean
    |torque| 0.0040 -> 0.0084 N m (x 2.1), PIP RMS 0.28 -> 0.47 deg (x 1.7), MCP 1.42 -> 2.44 deg. (With
    MuJoCo's soft default stops and no armature the deficit was x 8-17 and the trial marginally infeasible;
    which of the two changes shrank it is not separated here.) Only the directions are asserted,
    with margins inside the measured ones."""
    capped = IMPEDANCE + PRIOR + ["excitation_bounds.FDSI=[0,0.15]", "cmc.error_limit_deg=30"]
    strong = _run(capped)
    weak = _run(capped + ["muscles.FDSI.f0_scale=0.5"])
    assert strong["status"] == "ok", strong["reason"]
    assert weak["device_mean_torque_Nm"] > 1.5 * strong["device_mean_torque_Nm"]
    assert weak["rms_deg_pip"] > 1.3 * strong["rms_deg_pip"]
    assert weak["rms_deg_mcp"] > 1.3 * strong["rms_deg_mcp"]


def test_assist_as_needed_assists_less_at_85_than_at_15_percent_recovery_and_the_patient_works_more():
    low = _run(AAN + PRIOR, lambda d: recovery(d, level=0.15))
    high = _run(AAN + PRIOR, lambda d: recovery(d, level=0.85))
    for m in (low, high):
        assert m["status"] == "ok", m["reason"]
    # assistance: adapted stiffness, commanded torque and tension all lower at 85 %
    # (measured: stiffness 0.38 -> 0.20 N m/rad, |torque| 0.095 -> 0.0066 N m, tension 8.3 -> 2.5 N)
    assert high["device_mean_stiffness_Nm_per_rad"] < low["device_mean_stiffness_Nm_per_rad"]
    assert high["device_mean_torque_Nm"] < 0.7 * low["device_mean_torque_Nm"]
    assert high["device_mean_tension_N"] < 0.6 * low["device_mean_tension_N"]
    # the patient's effort rises accordingly (measured mean excitation 0.108 -> 0.206)
    assert high["patient_mean_excitation"] > 1.5 * low["patient_mean_excitation"]
    # and the better-recovered patient tracks better at MCP, the joint the device drives hardest
    # (measured RMS 7.0 -> 1.1 deg; PIP 2.9 -> 0.36 and DIP 6.4 -> 0.45 deg)
    assert high["rms_deg_mcp"] < low["rms_deg_mcp"]


def _pretension_member() -> list[str]:
    """Design overrides giving the central member of the variant that fits the cables' pretension
    (models/ensemble_plausible_pretension.csv)."""
    import pandas as pd

    from tests.conftest import MODELS

    table = pd.read_csv(MODELS / "ensemble_plausible_pretension.csv")
    row = table[table["central"]].iloc[0]
    return [f"{c}={float(row[c])!r}" for c in table.columns if c.startswith("design.")]


def test_an_impedance_device_holds_the_default_patient_and_not_one_whose_cables_carry_a_pretension():
    """The default patient with the device at 1 kHz, no reserves, finger sensing, 2 s of the healthy motion:
    impedance at K = 0.2, 0.5 and 1 N m/rad runs to the end within 2.5 deg per joint, the cables doing
    work beyond their 0.5 N floor. The central member of the calibration that fits a cable pretension
    (exotendon_fpmax 0.52 of 180 N) is not held at K = 0.5: the pretension is the device's own load."""
    base = DEVICE + ["device.controller=impedance"]
    for K in (0.2, 0.5, 1.0):
        m = _run(base + [f"device.gains.stiffness_Nm_per_rad={K}"])
        assert m["status"] == "ok", (K, m["reason"])
        for joint in ("mcp", "pip", "dip"):
            assert m[f"rms_deg_{joint}"] <= 2.5, (K, joint)
        assert m["device_mean_tension_N"] > 1.5 + 0.5, K
        assert m["limit_torque_share"] < 0.02, K
    preloaded = _run(base + ["device.gains.stiffness_Nm_per_rad=0.5"] + _pretension_member())
    assert preloaded["status"] != "ok" or max(preloaded[f"rms_deg_{j}"] for j in ("mcp", "pip", "dip")) > 2.5
