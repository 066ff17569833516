"""Models beyond the finger, as users bring them (built here in MJCF): joints coupled by equality
constraints are tracked with the constraint in the linearisation, and a free-floating root is held at its
pose by residual forces and moments (OpenSim's RRA/CMC pelvis residuals), which the metrics and series
report."""

from __future__ import annotations

import numpy as np
import pytest

from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.io.opensim import read_storage, write_trial_sto
from fingerexo_cli.sim.trial import run_trial

COUPLING = 0.5          # b = COUPLING * a, by an <equality joint>
ARM = """
<body name="upper" pos="{pos}"><joint name="a" type="hinge" axis="0 1 0" range="-90 90"/>
  <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="1"/>
  <body name="lower" pos="0.3 0 0"><joint name="b" type="hinge" axis="0 1 0" range="-90 90"/>
    <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="1"/></body></body>"""


def _model(tmp_path, free_root: bool, gravity: str = "0 0 -9.81") -> str:
    arm = ARM.format(pos="0.12 0 0.1" if free_root else "0 0 0")
    body = (f'<body name="torso" pos="0 0 1"><freejoint name="root"/><geom type="box" size="0.1 0.05 0.2" '
            f'mass="5"/>{arm}</body>') if free_root else arm
    xml = f"""<mujoco><option timestep="0.001" gravity="{gravity}"/>
<default><joint damping="0.05" armature="0.001"/></default>
<worldbody>{body}</worldbody>
<equality><joint joint1="b" joint2="a" polycoef="0 {COUPLING} 0 0 0"/></equality>
<actuator><motor name="ma" joint="a" gear="20" ctrlrange="-1 1" ctrllimited="true"/>
<motor name="mb" joint="b" gear="20" ctrlrange="-1 1" ctrllimited="true"/></actuator></mujoco>"""
    path = tmp_path / ("free.xml" if free_root else "coupled.xml")
    path.write_text(xml)
    return str(path)


def _trial(model: str, joint: str = "a", duration_s: float = 2.0):
    spec = TrialSpec.model_validate({"model": model, "trajectory": {
        "duration_s": duration_s, "frequency_hz": 1.0, "joints": {joint: {"amplitude_deg": 20.0}},
        "coupled": {}, "held_deg": {}}})
    return run_trial(spec)


def _angles(result) -> dict[str, np.ndarray]:
    return dict(zip(result.attrs["joint_angle_rad"], result.series["joint_angle_rad"].T))


@pytest.mark.parametrize("tracked", ["a", "b"])
def test_a_joint_coupled_by_an_equality_constraint_tracks(tmp_path, tracked):
    """Held at the last step's force, the coupling carries the previous interval's share of the torque and
    the trial is lost within 0.3-0.8 s (10 deg); in the linearisation it tracks."""
    result = _trial(_model(tmp_path, free_root=False), tracked)
    assert result.metrics["status"] == "ok", result.metrics["reason"]
    assert result.metrics[f"rms_deg_{tracked}"] <= 2.5
    q = _angles(result)
    assert np.rad2deg(np.abs(q["b"] - COUPLING * q["a"])).max() < 1.0, "the coupling holds"


def test_the_actuators_share_a_coupled_load_as_the_coupling_transmits_it(tmp_path):
    """Through an exact (workless) coupling, b's motor acts on a with COUPLING times its torque: equal
    costs make the least-effort split tau_b / tau_a = COUPLING, not a motor pushing against the coupling."""
    m = _trial(_model(tmp_path, free_root=False)).metrics
    assert m["mean_torque_Nm_mb"] / m["mean_torque_Nm_ma"] == pytest.approx(COUPLING, rel=0.1)


def test_a_free_root_is_held_by_residuals_that_carry_its_weight(tmp_path):
    """No ground under a floating torso: the residuals hold the whole body up, so over whole periods of
    the arm's motion their mean vertical force is the subtree's weight (momentum is back where it
    started), the horizontal one is ~0, and the trial is 'residual_limited', not 'ok'."""
    result = _trial(_model(tmp_path, free_root=True))
    m = result.metrics
    assert m["status"] == "residual_limited", m["reason"]
    assert m["rms_deg_a"] <= 2.5
    assert m["root_drift_mm"] < 10.0 and m["root_drift_deg"] < 1.0
    force = result.series["residual_force_N"]                 # world FX, FY, FZ of the root
    assert result.attrs["residual_force_N"] == ["root_FX", "root_FY", "root_FZ"]
    weight_N = 7.0 * 9.81
    assert force[:, 2].mean() == pytest.approx(weight_N, rel=0.03)
    assert abs(force[:, 0].mean()) < 0.1 * np.abs(force[:, 0]).max()
    assert m["residual_ratio"] == pytest.approx(m["peak_residual_force_N"] / weight_N)


def test_without_gravity_the_residuals_only_answer_the_arms_motion(tmp_path):
    result = _trial(_model(tmp_path, free_root=True, gravity="0 0 0"))
    m = result.metrics
    assert m["status"] == "ok", m["reason"]
    assert m["rms_deg_a"] <= 2.5
    assert np.isnan(m["residual_ratio"]), "no weight to compare the residuals with"
    force = result.series["residual_force_N"]
    assert np.abs(force).max() > 1.0, "swinging the arm pushes the torso"
    assert np.abs(force.mean(axis=0)).max() < 0.1 * np.abs(force).max(), "no net impulse over whole periods"


def test_every_joint_is_in_the_series_and_the_states_file(tmp_path):
    result = _trial(_model(tmp_path, free_root=False), duration_s=0.5)
    assert result.attrs["q_rad"] == ["a"] and result.attrs["joint_angle_rad"] == ["a", "b"]
    write_trial_sto(tmp_path, result.series, result.attrs, _model(tmp_path, free_root=False), 0.001)
    states = read_storage(tmp_path / "states.sto")
    assert {"a", "b", "b_u"} <= set(states.columns)
    np.testing.assert_allclose(states.columns["b"][:-1], np.rad2deg(_angles(result)["b"]), atol=1e-6)


def test_outputs_name_what_the_model_has(tmp_path):
    """No finger, no device: no exoskeleton defaults in the spec as run, no device metrics; the primary
    error under its neutral name (the finger's name an alias of it)."""
    result = _trial(_model(tmp_path, free_root=False), duration_s=0.2)
    spec = result.spec
    assert spec.exotendons == [] and spec.trajectory.held_deg == {} and spec.cmc.weights == {"a": 1000.0}
    assert not [k for k in result.metrics if k.startswith("device_")]
    assert result.metrics["primary_angle_error_deg"] == result.metrics["rms_deg_a"]
    assert result.metrics["finger_angle_error_deg"] == result.metrics["primary_angle_error_deg"]
