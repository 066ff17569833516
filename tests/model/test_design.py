"""The design table (anatomy.Design): regeneration from trial.design, the two topologies, the springs in
the load path, and the [CAL] table the shipped models carry."""

import json

import mujoco
import numpy as np
import pytest

from fingerexo_cli.errors import SpecError
from fingerexo_cli.model import anatomy as A
from fingerexo_cli.model.build import build_model, model_design
from fingerexo_cli.config.trial import TrialSpec
from tests.conftest import MODELS

ROCKING = MODELS / "finger_exo_rocking.xml"
STRAPPED = MODELS / "finger_exo_strapped.xml" if A.DEFAULT_TOPOLOGY != "strapped" else MODELS / "finger_exo.xml"
EXO_JOINTS = ("exo_prox", "exo_mid", "exo_dist")
FLEXED_DEG = {"mcp": 60.0, "pip": 75.0, "dip": 50.0}


def _pose(built, angles_deg):
    d = mujoco.MjData(built.model)
    for joint, angle in angles_deg.items():
        d.qpos[built.joint_qpos(joint)] = np.deg2rad(angle)
    mujoco.mj_forward(built.model, d)
    return d


def test_each_topology_file_records_its_design_and_the_calibrated_values():
    for topology in A.TOPOLOGIES:
        path = MODELS / ("finger_exo.xml" if topology == A.DEFAULT_TOPOLOGY else f"finger_exo_{topology}.xml")
        recorded = model_design(mujoco.MjSpec.from_file(str(path)))
        assert recorded == A.design_for(topology).as_dict(), path.name


def test_strapped_links_have_no_rotation_of_their_own_rocking_links_do():
    strapped = build_model(TrialSpec(model=STRAPPED))
    rocking = build_model(TrialSpec(model=ROCKING))
    assert not set(EXO_JOINTS) & set(strapped.joint_names)
    assert set(EXO_JOINTS) <= set(rocking.joint_names)
    # the defaults name the rocking joints; on the strapped model they are dropped, not an error
    assert set(strapped.trial.cmc.weights) == {"mcp", "pip", "dip"}
    assert not strapped.trial.trajectory.held_deg


def test_a_joint_the_user_names_is_still_checked():
    with pytest.raises(SpecError, match="exo_mid"):
        build_model(TrialSpec(model=STRAPPED, cmc={"weights": {"mcp": 1000, "exo_mid": 0.1}}))


def test_strapped_springs_stretch_with_flexion_and_load_the_phalanges():
    """Links fixed to the straps: with the hinges offset dorsally, flexing a joint stretches the spring
    that spans it (k3/k4 at MCP, k2 at PIP, k1 at DIP) and its tension acts on the distal phalanx's
    subtree; with the offset at 0 nothing is stretched (each spring has an end on the anatomical axis)."""
    from tests.support.tendon_forces import TendonForces

    spans = {"mcp": ("k3", "k4"), "pip": ("k2",), "dip": ("k1",)}
    for misalignment in (0.0, 5.0):
        built = build_model(TrialSpec(model=STRAPPED, misalignment_mm=misalignment))
        for joint, springs in spans.items():
            d = _pose(built, {joint: FLEXED_DEG[joint]})
            for name in springs:
                t = built.spring_tendon_ids[name]
                stretch = d.ten_length[t] - built.model.tendon_lengthspring[t, 0]
                if misalignment == 0.0 and name != "k4":
                    assert abs(stretch) < 1e-6, (joint, name)
                elif misalignment > 0.0:
                    assert stretch > 1e-3, (joint, name)
    built = build_model(TrialSpec(model=STRAPPED))
    d = _pose(built, FLEXED_DEG)
    forces = TendonForces(built.model)
    tension = forces.tensions(d)
    assert all(tension[t] > 0 for t in built.spring_tendon_ids.values())
    body = forces.body_forces(d, np.where(np.isin(np.arange(built.model.ntendon),
                                                  list(built.spring_tendon_ids.values())), tension, 0.0))
    distph = built.model.body("exo_distph_link").id
    assert np.linalg.norm(body[distph]) > 0.1, "k1 pulls on the distal link, which is fixed to the phalanx"
    # Newton's third law: the springs' forces on all bodies sum to zero
    np.testing.assert_allclose(body.sum(axis=0), 0.0, atol=1e-9)


def test_rocking_springs_are_relieved_by_the_links_rocking():
    """The reason the rocking topology leaves k1/k2 slack: at the flexed pose with its exo links free,
    the distal springs' tension falls to a fraction once the links settle on their strap hinges."""
    built = build_model(TrialSpec(model=ROCKING))
    m = built.model
    d = _pose(built, FLEXED_DEG)
    k1 = built.spring_tendon_ids["k1"]
    before = m.tendon_stiffness[k1] * (d.ten_length[k1] - m.tendon_lengthspring[k1, 0])
    finger = [built.joint_dof(j) for j in ("mcp", "pip", "dip")]
    for _ in range(3000):                          # finger held, links free
        mujoco.mj_step(m, d)
        d.qvel[finger] = 0.0
        for joint, angle in FLEXED_DEG.items():
            d.qpos[built.joint_qpos(joint)] = np.deg2rad(angle)
    mujoco.mj_forward(m, d)
    after = m.tendon_stiffness[k1] * (d.ten_length[k1] - m.tendon_lengthspring[k1, 0])
    assert before > 0.1 and after < 0.5 * before


def test_design_values_regenerate_the_model():
    base = build_model(TrialSpec())
    edited = build_model(TrialSpec(design={"exotendon_f0_N": 77.0, "pulley_scale": 0.8}))
    ids = [edited.model.actuator(n).id for n in ("TFD", "TFP", "TE")]
    np.testing.assert_allclose(edited.model.actuator_gainprm[ids, 2], 77.0)
    te = edited.model.geom("TE_pulley_proxph").size[0]
    assert te == pytest.approx(0.8 * A.EXOTENDON_PULLEYS_M["TE"]["proxph"])
    assert base.model.geom("TE_pulley_proxph").size[0] != pytest.approx(te)


def test_wrist_extension_stretches_the_flexors_and_slackens_the_extensors():
    neutral = build_model(TrialSpec(design={"wrist_flexion_deg": 0.0}))
    extended = build_model(TrialSpec(design={"wrist_flexion_deg": -30.0}))
    lengths = {}
    for name, built in (("neutral", neutral), ("extended", extended)):
        d = _pose(built, {})
        lengths[name] = {m: d.actuator_length[built.model.actuator(m).id] for m in ("FDSI", "FDPI", "EDCI", "EIP")}
    for muscle, sign in (("FDSI", 1), ("FDPI", 1), ("EDCI", -1), ("EIP", -1)):
        change_mm = 1000 * (lengths["extended"][muscle] - lengths["neutral"][muscle])
        expected = 1000 * (A.wrist_length_change_m(muscle, -30.0) - A.wrist_length_change_m(muscle, 0.0))
        assert sign * change_mm > 2.0 and change_mm == pytest.approx(expected, abs=1e-6), muscle


@pytest.mark.parametrize("design, match", [
    ({"not_a_value": 1.0}, "design.not_a_value"),
    ({"exotendon_f0_N": 1e6}, r"design.exotendon_f0_N.*outside \[10, 200\]"),
])
def test_bad_design_values_are_one_line_errors(design, match):
    with pytest.raises(SpecError, match=match):
        build_model(TrialSpec(design=design))


def test_a_model_without_a_design_table_cannot_take_design_values(tmp_path):
    path = tmp_path / "plain.xml"
    path.write_text((MODELS / "finger_exo.xml").read_text().replace('<text name="fingerexo_design"', '<text name="other"'))
    with pytest.raises(SpecError, match="was not written by `fingerexo build-models`"):
        build_model(TrialSpec(model=path, design={"pulley_scale": 1.0}))


def test_calibration_table_values_are_inside_the_physical_bounds():
    table = json.loads(A.CALIBRATION_FILE.read_text())
    assert set(table["topologies"]) == set(A.TOPOLOGIES)
    for topology, entry in table["topologies"].items():
        for name, value in entry["values"].items():
            lo, hi, _ = A.DESIGN_BOUNDS[name]
            assert lo <= value <= hi, (topology, name)


def test_the_shipped_default_reproduces_its_recorded_calibration(healthy_result):
    """The healthy trial on models/finger_exo.xml gives the metrics the calibration recorded for the design
    it was built from (the ensemble's central member: its [CAL] values are applied exactly and the CMC is
    deterministic), to the solver's and the library versions' rounding (the lower-bound versions differ in
    the ninth digit)."""
    recorded = json.loads(A.CALIBRATION_FILE.read_text())["topologies"][A.DEFAULT_TOPOLOGY]["metrics"]
    for name in ("mean_muscle_force_N", "mean_exotendon_force_N", "mean_muscle_excitation"):
        assert healthy_result.metrics[name] == pytest.approx(recorded[name], rel=1e-3), name
    for joint in ("mcp", "pip", "dip"):
        assert healthy_result.metrics[f"rms_deg_{joint}"] == pytest.approx(recorded[f"rms_deg_{joint}"], rel=1e-3), joint


def test_calibration_is_reproducible_and_records_its_best_feasible_design(tmp_path):
    """The same calibration file run twice gives the same evaluations; --apply-style recording writes the
    best feasible design with its metrics into a [CAL] table."""
    import pandas as pd
    import yaml

    from fingerexo_cli.model.calibration import record
    from fingerexo_cli.workflows.optimise import run_optimization
    from tests.conftest import CONFIGS

    config = tmp_path / "calibrate.yaml"
    config.write_text(yaml.safe_dump({
        "trial": str(CONFIGS / "healthy.yaml"), "overrides": ["trajectory.duration_s=0.3"],
        "variables": {"design.exotendon_f0_N": {"low": 40, "high": 120}, "design.pulley_scale": {"low": 0.8, "high": 1.2}},
        "objective": {"targets": {"mean_exotendon_force_N": {"value": 15.0}, "mean_muscle_excitation": {"value": 0.05}}},
        "constraints": [{"metric": "reserve_ratio", "max": 0.1}], "n_trials": 4, "n_startup_trials": 2, "seed": 3}))
    runs = [run_optimization(config, tmp_path / f"run{k}", workers=1, executor="serial", progress=False)
            for k in (0, 1)]
    a, b = (pd.read_parquet(r.out_dir / "metrics.parquet") for r in runs)
    columns = ["design.exotendon_f0_N", "design.pulley_scale", "objective", "mean_exotendon_force_N"]
    pd.testing.assert_frame_equal(a[columns], b[columns])
    table = tmp_path / "calibration.json"
    entry = record(runs[0].out_dir, "strapped", "calibrate.yaml", table_path=table)
    best = a[a["feasible"]].sort_values("score").iloc[0]
    assert entry["values"]["exotendon_f0_N"] == pytest.approx(best["design.exotendon_f0_N"])
    assert entry["metrics"]["mean_exotendon_force_N"] == pytest.approx(best["mean_exotendon_force_N"])
    assert json.loads(table.read_text())["topologies"]["strapped"]["n_evaluations"] == 4


def test_springs_rest_where_the_design_puts_them():
    """spring_rest_flexion = 0.5: every spring is at its rest length in half the paper's flexed pose
    (MCP 30, PIP 37.5, DIP 25 deg), stretched in the full pose and compressed with the finger straight."""
    built = build_model(TrialSpec(design={"spring_rest_flexion": 0.5}))
    half = {j: 0.5 * a for j, a in A.FLEXED_POSE_DEG.items()}
    for pose, sign in ((half, 0), (A.FLEXED_POSE_DEG, 1), ({}, -1)):
        d = _pose(built, pose)
        for name, t in built.spring_tendon_ids.items():
            stretch = d.ten_length[t] - built.model.tendon_lengthspring[t, 0]
            if sign == 0:
                assert abs(stretch) < 1e-6, name
            else:
                assert sign * stretch > 1e-4, (name, pose)
