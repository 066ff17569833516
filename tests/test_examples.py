"""The shipped examples on public models nobody here wrote (``configs/examples/``, MyoSuite's models read
from ``../shared/external/``): each config is run as it ships, with no weights or held joints of this
package's finger, and its tracking, status and actuator outputs are checked."""

from __future__ import annotations

import numpy as np
import pytest

from fingerexo_cli.batch.plan import load_trial
from fingerexo_cli.sim.trial import run_trial
from tests.conftest import CONFIGS, shared_path

EXAMPLES = CONFIGS / "examples"
MODEL_OF = {
    "myohand_index": ("external", "myo_sim", "hand", "myohand.xml"),
    "myofinger": ("external", "myofinger", "finger", "myofinger_v0.xml"),
    "motorfinger": ("external", "myofinger", "finger", "motorfinger_v0.xml"),
    "myoelbow": ("external", "myoelbow", "myo_sim", "elbow", "myoelbow_1dof6muscles.xml"),
    "myoelbow_exo": ("external", "myoelbow", "myo_sim", "elbow", "myoelbow_1dof6muscles_1dofexo.xml"),
    "myohand_index_exo": ("external", "myo_sim", "hand", "myohand.xml"),      # + models/hosts/ mount files
    "myohand_four_exo": ("external", "myo_sim", "hand", "myohand.xml"),
}


@pytest.fixture(scope="module")
def results():
    cache = {}

    def run(name):
        if name not in cache:
            shared_path(*MODEL_OF[name])
            cache[name] = run_trial(load_trial(EXAMPLES / f"{name}.yaml"))
        return cache[name]
    return run


def _rms(metrics) -> dict[str, float]:
    return {k.removeprefix("rms_deg_"): v for k, v in metrics.items() if k.startswith("rms_deg_")}


def test_every_example_has_a_test():
    assert sorted(p.stem for p in EXAMPLES.glob("*.yaml")) == sorted(MODEL_OF)


def test_the_hand_tracks_the_index_finger_within_one_degree_per_joint(results):
    r = results("myohand_index")
    rms = _rms(r.metrics)
    assert {"mcp2_flexion", "pm2_flexion", "md2_flexion"} <= set(rms)     # tracked without a weights list
    assert r.metrics["status"] == "ok", r.metrics["reason"]
    assert max(rms.values()) <= 1.0, rms
    assert r.metrics["worst_joint_rms_deg"] == pytest.approx(max(rms.values()))


def test_the_elbow_tracks_within_half_a_degree(results):
    r = results("myoelbow")
    assert r.metrics["status"] == "ok", r.metrics["reason"]
    assert _rms(r.metrics)["r_elbow_flex"] <= 0.5


def test_the_elbow_exoskeleton_motor_is_a_torque_in_newton_metres(results):
    """MyoSuite's exo motor acts on the elbow joint (gear 8.5, gain 1): its output is gear x control, N m;
    it turns the joint through the motion's 90 deg; the muscles' outputs stay tensions in N."""
    r = results("myoelbow_exo")
    m, s, a = r.metrics, r.series, r.attrs
    assert m["status"] == "ok", m["reason"]
    assert _rms(m)["r_elbow_flex"] <= 0.5
    assert a["torque_Nm"] == ["Exo"] and "Exo" not in a["force_N"] and "mean_force_N_Exo" not in m
    k = a["excitation"].index("Exo")
    np.testing.assert_allclose(s["torque_Nm"][:, 0], 8.5 * s["excitation"][:, k], rtol=1e-9, atol=1e-12)
    assert m["mean_torque_Nm_Exo"] > 0.0
    assert m["excursion_deg_Exo"] == pytest.approx(90.0, abs=2.0)
    assert np.all(s["force_N"] >= -1e-9)                       # muscles pull


def test_myofinger_with_opensim_sized_reserves_is_reserve_limited(results):
    r = results("myofinger")
    assert r.metrics["status"] == "reserve_limited"
    assert r.metrics["reserve_ratio"] > 0.1
    assert "the reserves carry" in r.metrics["reason"] and "%" in r.metrics["reason"]


def test_motorfinger_motors_pull_and_the_status_says_who_carried_the_torque(results):
    """Motors with ctrlrange [-1, 0] on tendons: they pull (tension = gear x -control >= 0, up to the gear)
    and carry torque; the status is ok only where the reserves stayed below 10 %."""
    r = results("motorfinger")
    m, s, a = r.metrics, r.series, r.attrs
    gear = {"extn": 20.0, "adabR": 5.0, "adabL": 5.0, "mflx": 10.0, "dflx": 10.0}
    for k, name in enumerate(a["force_N"]):
        assert np.all(s["force_N"][:, k] >= -1e-9) and np.all(s["force_N"][:, k] <= gear[name] + 1e-9)
    assert m["mean_force_N_extn"] > 1.0 and m["mean_force_N_dflx"] > 1.0
    if m["reserve_ratio"] <= 0.1:
        assert m["status"] == "ok"
    else:
        assert m["status"] == "reserve_limited" and "the reserves carry" in m["reason"]


def test_the_aggregate_summarises_the_joints_the_user_names(results):
    """finger_angle_error_deg is the mean RMS over ``aggregate_joints`` (default: the primary tracked
    joints); every tracked joint keeps its own rms_deg_<joint>."""
    base = results("myohand_index")
    named = run_trial(load_trial(EXAMPLES / "myohand_index.yaml",
                                 ["aggregate_joints=[mcp2_flexion, pm2_flexion, md2_flexion]"]))
    rms = _rms(named.metrics)
    index = [rms["mcp2_flexion"], rms["pm2_flexion"], rms["md2_flexion"]]
    assert named.metrics["finger_angle_error_deg"] == pytest.approx(np.mean(index))
    assert named.metrics["worst_joint_rms_deg"] == pytest.approx(max(index))
    assert base.metrics["finger_angle_error_deg"] == pytest.approx(np.mean(list(_rms(base.metrics).values())))
    assert rms == pytest.approx(_rms(base.metrics))              # the same trial, summarised differently


def test_the_four_finger_device_runs_to_the_end_with_each_module_pulling(results):
    """One module per long finger of MyoHand (models/hosts/myohand_four_exo.yaml): all four fingers track
    the paper's motion; each module's cables carry force and each one's springs load."""
    m = results("myohand_four_exo").metrics
    assert m["status"] == "ok", m["reason"]
    assert m["sim_s"] == pytest.approx(4.0)
    flexion = {j: v for j, v in _rms(m).items() if "flexion" in j and j[:2] in ("mc", "pm", "md")}
    assert len(flexion) == 12 and max(flexion.values()) <= 5.0, flexion
    assert m["reserve_ratio"] <= 0.1
    for prefix in ("", "middle_", "ring_", "little_"):
        assert m[f"mean_force_N_{prefix}TFD"] + m[f"mean_force_N_{prefix}TE"] > 0.1, prefix
        assert m[f"peak_spring_force_N_{prefix}k3"] > 0, prefix


def test_a_sweep_over_one_fingers_springs_leaves_the_other_modules_alone(tmp_path):
    """configs/examples/studies/myohand_four_exo_middle_k3k4.yaml: the middle module's k3 and k4 swept, the
    others fixed. The tracked motion fixes each spring's stretch, so the swept springs' peak forces scale
    with their stiffness and the index module's stay as they were."""
    import pandas as pd

    from fingerexo_cli.batch.study import run_study

    shared_path(*MODEL_OF["myohand_four_exo"])
    study = EXAMPLES / "studies" / "myohand_four_exo_middle_k3k4.yaml"
    summary = run_study(study, tmp_path / "out", workers=2, progress=False)
    assert summary.counts["ok"] == 4
    m = pd.read_parquet(tmp_path / "out" / "metrics.parquet")
    for spring in ("k3", "k4"):
        by = m.groupby(f"springs.middle_{spring}")[f"peak_spring_force_N_middle_{spring}"].mean()
        ratio = by.iloc[-1] / by.iloc[0]
        stiffness_ratio = by.index[-1] / by.index[0]
        assert ratio == pytest.approx(stiffness_ratio, rel=0.05), (spring, ratio, stiffness_ratio)
    index_k3 = m["peak_spring_force_N_k3"]
    assert index_k3.max() - index_k3.min() <= 0.005 * index_k3.mean()
