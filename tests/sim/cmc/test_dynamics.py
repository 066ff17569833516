"""The CMC's linearisation is MuJoCo's own dynamics; the activation inversion reaches its target."""

import mujoco
import pytest
import numpy as np

from fingerexo_cli.sim.cmc.dynamics import Linearizer
from tests.conftest import MODELS


def _state(model, seed):
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    data.qpos[:] = rng.uniform(0.1, 0.6, model.nq)
    data.qvel[:] = rng.normal(size=model.nv) * 0.3
    data.act[:] = rng.uniform(0, 0.4, model.na)
    mujoco.mj_forward(model, data)
    return data, rng


def test_instantaneous_linearisation_equals_mj_forward():
    model = mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))
    data, rng = _state(model, 0)
    lin = Linearizer(model, horizon_s=0.0)
    lin.linearize(data)
    x = rng.uniform(0, 1, model.nu)
    data.act[:] = x
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(lin.qacc0 + x @ lin.qacc_per_unit, data.qacc, rtol=1e-6, atol=1e-6)


def test_interval_linearisation_predicts_the_mean_acceleration_better_than_instantaneous():
    """Over a 10 ms interval the finger moves quasi-statically: the implicit map predicts the velocity
    change of a forward simulation with fixed activations far better than the instantaneous one
    (measured relative errors 0.32 against 2.19 with the joints' armature; < 0.05 x without it, where the
    phalanges' own inertia makes the instantaneous acceleration still less representative)."""
    model = mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))
    errors = {}
    for horizon in (0.0, 0.01):
        data, _ = _state(model, 1)
        data.qvel[:] = 0.0
        model.actuator_dynprm[:, :2] = 1e6      # freeze activations over the interval
        mujoco.mj_forward(model, data)
        lin = Linearizer(model, horizon_s=horizon)
        lin.linearize(data)
        predicted = lin.qacc0 + data.act @ lin.qacc_per_unit
        v0 = data.qvel.copy()
        for _ in range(10):
            mujoco.mj_step(model, data)
        actual = (data.qvel - v0) / 0.01
        errors[horizon] = np.linalg.norm(predicted - actual) / np.linalg.norm(actual)
    assert errors[0.01] < 1.0 and errors[0.01] < 0.2 * errors[0.0]


TWO_FINGERS = """
<mujoco>
  <option timestep="0.001"/>
  <worldbody>
    <body name="palm">
      <joint name="wrist" type="hinge" axis="0 1 0"/>
      <geom type="box" size="0.02 0.01 0.005" mass="0.05"/>
      <site name="w0" pos="-0.02 0 0.01"/>
      <body name="a" pos="0.02 0.01 0">
        <joint name="a" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.03 0 0" size="0.005" mass="0.01"/>
        <site name="a0" pos="0.005 0 0.008"/><site name="a1" pos="0.025 0 0.008"/>
      </body>
      <body name="b" pos="0.02 -0.01 0">
        <joint name="b" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.03 0 0" size="0.005" mass="0.01"/>
        <site name="b0" pos="0.005 0 0.008"/><site name="b1" pos="0.025 0 0.008"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="on_a"><site site="w0"/><site site="a0"/><site site="a1"/></spatial>
    <spatial name="on_b"><site site="w0"/><site site="b0"/><site site="b1"/></spatial>
    <spatial name="spring_b" stiffness="50" springlength="0.02"><site site="b0"/><site site="b1"/></spatial>
  </tendon>
  <actuator>
    <muscle name="m_a" tendon="on_a" lengthrange="0.03 0.06"/>
    <muscle name="m_b" tendon="on_b" lengthrange="0.03 0.06"/>
  </actuator>
</mujoco>
"""


def test_stiffness_columns_without_the_tendons_that_cross_none_of_their_dofs_are_the_full_models():
    """K's columns of finger a, from the model whose tendons on finger b only have no path, equal the
    full model's (to finite-difference rounding); the tendons crossing the wrist and a are found."""
    from fingerexo_cli.sim.cmc.dynamics import tendons_crossing

    model = mujoco.MjModel.from_xml_string(TWO_FINGERS)
    data, _ = _state(model, 3)
    mujoco.mj_step1(model, data)
    a = np.array([model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "a")]])
    np.testing.assert_array_equal(tendons_crossing(model, a), [True, False, False])
    # (structural: spring_b's sites are both on b, but its Jacobian's chain includes the wrist: kept)
    np.testing.assert_array_equal(tendons_crossing(model, [0]), [True, True, True])
    full = Linearizer(model, horizon_s=0.01, stiffness_dofs=a)
    reduced = Linearizer(model, horizon_s=0.01, stiffness_dofs=a, frequent_dofs=a)
    assert reduced._reduced is not None and list(reduced._reduced.tendon_num) == [3, 0, 0]
    full.linearize(data)
    reduced.linearize(data)
    assert np.abs(full.stiffness[:, a]).max() > 1e-4
    np.testing.assert_allclose(reduced.stiffness, full.stiffness, rtol=0, atol=1e-7 * np.abs(full.stiffness).max())
    np.testing.assert_allclose(reduced.qacc_per_unit, full.qacc_per_unit, rtol=1e-6, atol=0)
    assert list(model.tendon_num) == [3, 3, 2]          # the trial's own model is untouched


def _tendon_jacobian_support(model: mujoco.MjModel, n_poses: int, seed: int) -> np.ndarray:
    """(ntendon, nv) bool: where the tendon Jacobian's value is non-zero at any of ``n_poses`` random
    poses inside the joints' ranges."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    support = np.zeros((model.ntendon, model.nv), dtype=bool)
    dense = np.zeros((model.ntendon, model.nv))
    for _ in range(n_poses):
        mujoco.mj_resetData(model, data)
        for j in range(model.njnt):
            if model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-0.5, 0.5)
                data.qpos[model.jnt_qposadr[j]] = rng.uniform(lo, hi)
        mujoco.mj_fwdPosition(model, data)
        mujoco.mju_sparse2dense(dense, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
        support |= np.abs(dense) > 0
    return support


@pytest.mark.parametrize("source", ["two_fingers", "finger_exo", "myohand"])
def test_a_tendon_said_to_cross_none_of_a_dofs_has_no_moment_arm_about_it_at_any_pose(source):
    """Never optimistic: wherever the tendon Jacobian is non-zero at some pose, the tendon is reported
    as crossing that dof (asked one dof at a time), on every MuJoCo release the package accepts."""
    from fingerexo_cli.sim.cmc.dynamics import tendons_crossing
    from tests.conftest import MODELS, shared_path

    if source == "two_fingers":
        model = mujoco.MjModel.from_xml_string(TWO_FINGERS)
    elif source == "finger_exo":
        model = mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))
    else:
        model = mujoco.MjModel.from_xml_path(str(shared_path("external", "myo_sim", "hand", "myohand.xml")))
    support = _tendon_jacobian_support(model, n_poses=6, seed=0)
    crossing = np.stack([tendons_crossing(model, [dof]) for dof in range(model.nv)], axis=1)
    missed = support & ~crossing
    assert not missed.any(), [(model.tendon(t).name, int(d)) for t, d in zip(*np.nonzero(missed))][:5]
    # and it is not vacuous: some tendon crosses some dof, and (on the hands) some tendon crosses not all
    assert crossing.any()
    if source != "finger_exo":
        assert not crossing.all()
