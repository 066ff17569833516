"""Model verification: moment arms against the Holzbaur rebuild, musculotendon length ranges against the
full-arm model, the relaxed rest posture, energy conservation, and the spring topology."""

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model import anatomy as A
from fingerexo_cli.model.generate import relaxed_posture_deg
from tests.conftest import MODELS, shared_path

JOINTS = ("mcp", "pip", "dip")
MUSCLES = ("FDSI", "FDPI", "EDCI", "EIP")
# Where the model departs from the Holzbaur path on purpose: the flexor pulleys at PIP/DIP
# (models/README.md) hold FDSI/FDPI at a near-constant moment arm. Everywhere else it is Holzbaur's.
PULLEYED = {("pip", "FDSI"), ("pip", "FDPI"), ("dip", "FDPI")}


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))


def moment_arms_mm(model, joint, angle_deg, tendons):
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[model.joint(joint).id]] = np.deg2rad(angle_deg)
    mujoco.mj_forward(model, data)
    jac = np.zeros((model.ntendon, model.nv))
    mujoco.mju_sparse2dense(jac, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
    dof = model.jnt_dofadr[model.joint(joint).id]
    return np.array([-1000 * jac[model.tendon(t).id, dof] for t in tendons])


def test_moment_arms_against_holzbaur_rebuild(model, capsys):
    data = np.loadtxt(shared_path("facts", "moment_arms_holzbaur_rebuilt_mm.csv"), delimiter=",")
    diffs = {}
    for row in data:
        joint, angle = JOINTS[int(row[0])], row[1]
        ours = moment_arms_mm(model, joint, angle, [f"{m}_path" for m in MUSCLES])
        for muscle, value, ref in zip(MUSCLES, ours, row[2:]):
            diffs.setdefault((joint, muscle), []).append(value - ref)
    with capsys.disabled():
        print("\nmoment arm, model - Holzbaur rebuild (mm): joint muscle  max|diff|  mean diff")
        for (joint, muscle), d in sorted(diffs.items()):
            print(f"  {joint:4s} {muscle:5s} {np.abs(d).max():8.2f} {np.mean(d):8.2f}")
    for key, d in diffs.items():
        if key in PULLEYED:
            assert np.abs(d).max() < 6.0, key   # pulley: larger in extension, equal in deep flexion
        else:
            assert np.abs(d).max() < 0.05, key  # identical geometry


def test_pulleys_hold_flexor_moment_arms_near_ketchum(model):
    """Ketchum 1978 (sources §3.1): FDS PIP 8.3, FDP PIP 9.8, FDP DIP 6.5 mm; ours sit below, capped by
    Holzbaur's path points, and stay within 1.5 mm of their value over 0-60 deg."""
    for joint, muscle, ketchum in (("pip", "FDSI", 8.3), ("pip", "FDPI", 9.8), ("dip", "FDPI", 6.5)):
        values = [moment_arms_mm(model, joint, a, [f"{muscle}_path"])[0] for a in range(0, 61, 10)]
        assert np.ptp(values) < 1.5
        assert 0.5 * ketchum < np.mean(values) <= ketchum


def test_length_ranges_within_10_percent_of_full_arm_model(model):
    for spec in A.MUSCLES:
        lo, hi = model.actuator_lengthrange[model.actuator(spec.name).id]
        ref_lo, ref_hi = spec.mh_length_range_m
        assert abs(lo - ref_lo) / ref_lo < 0.10, spec.name
        assert abs(hi - ref_hi) / ref_hi < 0.10, spec.name


def test_relaxed_rest_posture_in_young_adult_range():
    """Palm down, muscles relaxed, the wrist neutral (where the MCP spring reference is fitted: [YA] gives
    no wrist posture): MCP within the 16-44 deg passive equilibrium of young adults [YA]. The calibrated
    wrist (extended) flexes the relaxed finger further by tenodesis: the extended wrist stretches the
    flexors more than the extensors."""
    from fingerexo_cli.model.generate import finger_model_text

    assert A.design_for().wrist_flexion_deg < 0.0                    # the calibrated wrist is extended
    neutral = A.design_for().with_values(wrist_flexion_deg=0.0)
    posture = relaxed_posture_deg(mujoco.MjModel.from_xml_string(finger_model_text(neutral)), gravity=True)
    assert 16.0 <= posture["mcp"] <= 44.0
    assert posture["dip"] >= 0
    shipped = relaxed_posture_deg(mujoco.MjModel.from_xml_path(str(MODELS / "finger.xml")), gravity=True)
    assert shipped["mcp"] > posture["mcp"] and shipped["pip"] > posture["pip"]


def test_relaxed_finger_rests_flexed_at_every_joint():
    """Lee & Jung 2014: a relaxed finger rests flexed at every joint (a constraint of the calibration)."""
    model = mujoco.MjModel.from_xml_path(str(MODELS / "finger.xml"))
    posture = relaxed_posture_deg(model, gravity=True)
    assert all(posture[j] >= 5.0 for j in ("mcp", "pip", "dip")), posture


def test_passive_system_conserves_energy_without_damping(model):
    """Joint springs + spring tendons + gravity, no damping, no actuators, no limits: energy is constant."""
    m = mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo_rocking.xml"))    # the one with exo joints
    m.dof_damping[:] = 0.0
    m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_RK4)
    m.opt.timestep = 2e-5
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION) | int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    d = mujoco.MjData(m)
    for joint, angle in (("mcp", 10.0), ("pip", 40.0), ("dip", 30.0), ("exo_prox", 3.0)):
        d.qpos[m.jnt_qposadr[m.joint(joint).id]] = np.deg2rad(angle)
    mujoco.mj_forward(m, d)
    energies = []
    for _ in range(10000):
        mujoco.mj_step(m, d)
        energies.append(d.energy.sum())
    energies = np.array(energies)
    kinetic = d.energy[1]
    assert kinetic > 0 and np.abs(d.qvel).max() > 0.1, "the system must be moving for the test to mean anything"
    assert np.ptp(energies) < 1e-3 * np.abs(energies).max()


def test_springs_keep_their_length_at_zero_misalignment():
    """Each spring has one end on its (offset) hinge line: with the offset at zero, finger rotation leaves
    every spring at its rest length; with 5 mm it stretches them."""
    from fingerexo_cli.model.build import build_model
    from fingerexo_cli.config.trial import TrialSpec

    for misalignment, stretched in ((0.0, False), (5.0, True)):
        built = build_model(TrialSpec(misalignment_mm=misalignment))
        m = built.model
        d = mujoco.MjData(m)
        for joint, angle in (("mcp", 60.0), ("pip", 75.0), ("dip", 50.0)):
            d.qpos[built.joint_qpos(joint)] = np.deg2rad(angle)
        mujoco.mj_forward(m, d)
        stretch = [d.ten_length[t] - m.tendon_lengthspring[t, 0] for t in built.spring_tendon_ids.values()]
        if stretched:
            assert min(stretch) > 1e-3
        else:
            assert np.abs(stretch).max() < 1e-7   # 0.1 um: the file's 7-digit coordinates
