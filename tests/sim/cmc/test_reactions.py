"""Joint reactions: MuJoCo's inertial part plus the loads of every tendon on the joint's distal bodies."""

from pathlib import Path

import mujoco
import pytest
import numpy as np

from fingerexo_cli.sim.cmc.loop import Trajectory
from fingerexo_cli.sim.cmc.reactions import replay_reactions
from tests.support.tendon_forces import TendonForces
from fingerexo_cli.model.build import build_model
from fingerexo_cli.config.trial import TrialSpec


def _static_trajectory(built, qpos, act):
    m = built.model
    n = 1
    z = lambda k: np.zeros((n, k))
    return Trajectory(time_s=np.zeros(n), qpos=qpos[None], qvel=z(m.nv), act=act[None], ctrl=z(m.nu),
                      actuator_force=z(m.nu), active_force=z(m.nu), activation=z(m.nu), qfrc_actuator=z(m.nv), qfrc_limit=z(m.nv),
                      qacc_error=z(0), q_ref=z(0), tracked=[], tracked_dof=np.zeros(0, int),
                      tracked_qpos=np.zeros(0, int), primary=[], bound_active=np.zeros((n, m.nu), bool))


def test_finger_in_static_balance_loads_each_joint_with_the_weight_distal_to_it():
    """Actuators off, springs at rest (zero misalignment), joint spring references set so the joint
    springs hold the finger against gravity at q = 0: nothing accelerates, and each joint's reaction
    is the weight of everything distal to it, pointing up."""
    built = build_model(TrialSpec(misalignment_mm=0.0))
    m = built.model
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    data = mujoco.MjData(m)
    pose = np.zeros(m.nq)
    for joint in ("mcp", "pip", "dip"):
        pose[m.jnt_qposadr[m.joint(joint).id]] = np.deg2rad(20.0)       # away from the joint limits
    data.qpos[:] = pose
    mujoco.mj_forward(m, data)
    for joint in ("mcp", "pip", "dip"):
        j = m.joint(joint).id
        m.qpos_spring[m.jnt_qposadr[j]] = pose[m.jnt_qposadr[j]] + data.qfrc_bias[m.jnt_dofadr[j]] / m.jnt_stiffness[j]
    mujoco.mj_forward(m, data)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, data, mass)
    assert np.abs(mass @ data.qacc).max() < 1e-7          # N m: nothing is driven
    out = replay_reactions(built, _static_trajectory(built, pose, np.zeros(m.na)), ["mcp", "pip", "dip"])
    for k, seg in enumerate(("proxph", "midph", "distph")):
        root = m.body(seg).id
        subtree = [b for b in range(m.nbody) if _ancestor(m, b, root)]
        weight = m.body_mass[subtree].sum() * 9.81
        np.testing.assert_allclose(out["joint_reaction_N"][0, k], [0.0, 0.0, weight], atol=1e-4)


def _ancestor(m, body, root):
    while body > 0:
        if body == root:
            return True
        body = m.body_parentid[body]
    return False


def test_a_tendon_pulls_its_two_end_bodies_together_and_sums_to_zero():
    built = build_model(TrialSpec())
    m = built.model
    data = mujoco.MjData(m)
    data.qpos[built.joint_qpos("pip")] = 0.6
    data.act[:] = 0.3
    mujoco.mj_forward(m, data)
    tf = TendonForces(m)
    tension = tf.tensions(data)
    forces = tf.body_forces(data, tension)
    np.testing.assert_allclose(forces.sum(axis=0), 0.0, atol=1e-9)   # internal forces of the system
    assert np.all(tension[[m.tendon(f"{n}_path").id for n in ("FDSI", "FDPI", "TFD", "TE")]] > 0)
    # a flexor compresses the finger: the pull on the distal phalanx points back towards the palm
    only = np.zeros_like(tension)
    only[m.tendon("FDPI_path").id] = 10.0
    on_distal = tf.body_forces(data, only)[m.body("distph").id]
    direction = data.xpos[m.body("midph").id] - data.xpos[m.body("distph").id]
    assert on_distal @ direction > 0


def test_spring_loads_reach_each_joint_as_the_hand_computed_pull_on_its_subtree():
    """Strapped model, 5 mm misalignment, flexed pose, actuators off, every joint's spring reference set so
    the joints hold the finger against gravity and the stretched springs k1-k4 (nothing accelerates).
    Each spring pulls its two end bodies towards each other with T = k (L - L0) along the line between its
    sites. A joint's reaction is then the weight of its distal subtree (up) minus the pull of the springs
    with one end in that subtree: MCP - k3, k4 (base to proximal link); PIP - k2; DIP - k1. k1 and k2 are
    internal to the MCP subtree and cancel there."""
    built = build_model(TrialSpec(misalignment_mm=5.0))
    m = built.model
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    data = mujoco.MjData(m)
    pose = np.zeros(m.nq)
    for joint, angle in (("mcp", 40.0), ("pip", 50.0), ("dip", 30.0)):
        pose[m.jnt_qposadr[m.joint(joint).id]] = np.deg2rad(angle)
    for joint in ("mcp", "pip", "dip"):
        m.qpos_spring[m.jnt_qposadr[m.joint(joint).id]] = pose[m.jnt_qposadr[m.joint(joint).id]]
    data.qpos[:] = pose
    mujoco.mj_forward(m, data)
    tendon_torque = data.qfrc_passive.copy()                # joint springs at their reference: springs only
    for joint in ("mcp", "pip", "dip"):
        j = m.joint(joint).id
        m.qpos_spring[m.jnt_qposadr[j]] += (data.qfrc_bias[m.jnt_dofadr[j]] - tendon_torque[m.jnt_dofadr[j]]) / m.jnt_stiffness[j]
    mujoco.mj_forward(m, data)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, data, mass)
    assert np.abs(mass @ data.qacc).max() < 1e-7

    def pull(name, on_site):
        """Force of spring ``name`` on the body of its site ``on_site`` (N, world frame), by hand."""
        t = m.tendon(name).id
        sites = [m.wrap_objid[m.tendon_adr[t] + i] for i in range(m.tendon_num[t])]
        here = m.site(on_site).id
        other = sites[1] if sites[0] == here else sites[0]
        tension = m.tendon_stiffness[t] * (data.ten_length[t] - m.tendon_lengthspring[t, 0])
        assert tension > 0.05, name                          # stretched by the flexion
        d = data.site_xpos[other] - data.site_xpos[here]
        return tension * d / np.linalg.norm(d)

    out = replay_reactions(built, _static_trajectory(built, pose, np.zeros(m.na)), ["mcp", "pip", "dip"])
    springs_on = {"mcp": pull("k3", "k3_socket") + pull("k4", "k4_socket"), "pip": pull("k2", "k2_socket"),
                  "dip": pull("k1", "k1_socket")}
    for k, (joint, seg) in enumerate((("mcp", "proxph"), ("pip", "midph"), ("dip", "distph"))):
        root = m.body(seg).id
        weight = m.body_mass[[b for b in range(m.nbody) if _ancestor(m, b, root)]].sum() * 9.81
        expected = np.array([0.0, 0.0, weight]) - springs_on[joint]
        np.testing.assert_allclose(out["joint_reaction_N"][0, k], expected, atol=1e-6)
        assert np.linalg.norm(springs_on[joint]) > 0.2 * weight, joint   # the springs' share is not lost in the weight


def _moving_trajectory(built, n=3):
    """Three samples of a flexing, activated finger (5 mm misalignment: the springs are stretched)."""
    m = built.model
    traj = _static_trajectory(built, np.zeros(m.nq), np.zeros(m.na))
    for name in ("time_s", "qpos", "qvel", "act", "ctrl", "actuator_force", "active_force", "activation",
                 "qfrc_actuator", "bound_active"):
        value = getattr(traj, name)
        setattr(traj, name, np.repeat(value, n, axis=0))
    for k in range(n):
        for joint, angle in (("mcp", 20.0 + 10 * k), ("pip", 30.0), ("dip", 15.0 + 5 * k)):
            traj.qpos[k, built.joint_qpos(joint)] = np.deg2rad(angle)
            traj.qvel[k, built.joint_dof(joint)] = 0.5 * (k + 1)
        traj.act[k] = 0.1 + 0.1 * k
        traj.ctrl[k] = 0.2
    return traj


def test_replayed_tensions_lengths_and_velocities_are_the_states_own():
    """Each sample's state is set whole (qpos, qvel, act, ctrl) before it is read: a spring's tension is
    k (L - L0) with L the distance between its two sites (computed here from their positions), an
    actuated tendon's is the actuator's pull -F x gear, and the lengths and speeds are MuJoCo's."""
    built = build_model(TrialSpec(misalignment_mm=5.0))
    m = built.model
    traj = _moving_trajectory(built)
    out = replay_reactions(built, traj, ["mcp", "pip", "dip"])
    data = mujoco.MjData(m)
    for k in range(traj.n):
        data.qpos[:], data.qvel[:], data.act[:], data.ctrl[:] = traj.qpos[k], traj.qvel[k], traj.act[k], traj.ctrl[k]
        mujoco.mj_forward(m, data)
        mujoco.mj_rnePostConstraint(m, data)
        body = [int(m.jnt_bodyid[m.joint(j).id]) for j in ("mcp", "pip", "dip")]
        np.testing.assert_allclose(out["joint_reaction_N"][k], data.cfrc_int[body, 3:6], rtol=0, atol=1e-12)
        np.testing.assert_allclose(out["tendon_length_m"][k], data.ten_length, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out["tendon_velocity_m_s"][k], data.ten_velocity, rtol=0, atol=1e-12)
        for name, t in built.spring_tendon_ids.items():
            sites = [m.wrap_objid[m.tendon_adr[t] + i] for i in range(m.tendon_num[t])]
            length = np.linalg.norm(data.site_xpos[sites[0]] - data.site_xpos[sites[-1]])
            expected = m.tendon_stiffness[t] * (length - m.tendon_lengthspring[t, 0])
            assert abs(expected) > 1e-3, name
            assert out["tendon_tension_N"][k, t] == pytest.approx(expected, rel=1e-9), (name, k)
        for name in ("FDSI", "FDPI", "EDCI", "EIP", "TFD", "TFP", "TE"):
            a = m.actuator(name).id
            t = int(m.actuator_trnid[a, 0])
            pull = -data.actuator_force[a] * m.actuator_gear[a, 0] + m.tendon_stiffness[t] * (
                data.ten_length[t] - m.tendon_lengthspring[t, 0])
            assert pull > 0.0, name
            assert out["tendon_tension_N"][k, t] == pytest.approx(pull, rel=1e-9), (name, k)


def test_fixed_tendons_carry_no_tension_in_the_replay(tmp_path):
    """A tendon coupling joints (``fixed``) is not a cable: the replay reports 0 N for it, even with a
    stiffness of its own; the cables beside it keep their tensions."""
    spec = mujoco.MjSpec.from_file(str(Path(__file__).resolve().parents[3] / "models" / "finger_exo.xml"))
    coupling = spec.add_tendon(name="pip_dip", stiffness=[0.5, 0, 0])
    coupling.wrap_joint("pip", 1.0)
    coupling.wrap_joint("dip", -1.0)
    path = tmp_path / "coupled.xml"
    path.write_text(spec.to_xml())
    built = build_model(TrialSpec(model=path))
    m = built.model
    fixed = m.tendon("pip_dip").id
    assert int(m.wrap_type[m.tendon_adr[fixed]]) == int(mujoco.mjtWrap.mjWRAP_JOINT)
    out = replay_reactions(built, _moving_trajectory(built), ["mcp", "pip", "dip"])
    assert np.all(out["tendon_tension_N"][:, fixed] == 0.0)
    cables = [t for t in range(m.ntendon) if t != fixed]
    assert np.all(np.abs(out["tendon_tension_N"][:, cables]).max(axis=0) > 0.0)


def test_a_spring_with_a_rest_length_deadband_pulls_only_outside_it(tmp_path):
    """MuJoCo's tendon spring rests anywhere in [L_low, L_high]: k2 given a 2 mm deadband about its length
    at the pose pulls 0 N inside it, and k (L - L_high) once stretched past it."""
    built = build_model(TrialSpec(misalignment_mm=5.0))
    traj = _moving_trajectory(built, n=1)
    length = replay_reactions(built, traj, [])["tendon_length_m"][0, built.spring_tendon_ids["k2"]]
    spec = mujoco.MjSpec.from_file(str(built.path))
    for low, high, expected_sign in ((length - 1e-3, length + 1e-3, 0), (length - 3e-3, length - 2e-3, 1),
                                     (length + 2e-3, length + 3e-3, -1)):
        spec.tendon("k2").springlength = [low, high]
        path = tmp_path / "deadband.xml"
        path.write_text(spec.to_xml())
        edited = build_model(TrialSpec(model=path, misalignment_mm=5.0))
        t = edited.spring_tendon_ids["k2"]
        tension = replay_reactions(edited, traj, [])["tendon_tension_N"][0, t]
        k = edited.model.tendon_stiffness[t]
        edge = high if expected_sign > 0 else low
        assert tension == pytest.approx(0.0 if expected_sign == 0 else k * (length - edge), rel=1e-4, abs=1e-12), (low, high)
