"""The exoskeleton module on a host model's finger (``fingerexo_cli.model.hosted``), on MyoSuite's MyoHand:
the host keeps every joint, muscle and tendon as it was; the module's geometry follows the host's segments;
its springs are in the load path only through the misalignment; its exotendons flex and extend; a trial on
it tracks with the springs carrying load."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fingerexo_cli.errors import ModelError, SpecError
from fingerexo_cli.model import anatomy as A
from fingerexo_cli.model.hosted import SEGMENTS, host_finger, mounted_spec, read_mount
from tests.conftest import CONFIGS, MODELS, shared_path

INDEX = MODELS / "hosts" / "myohand_index_exo.yaml"
FOUR = MODELS / "hosts" / "myohand_four_exo.yaml"
FLEXION = {"mcp": "mcp2_flexion", "pip": "pm2_flexion", "dip": "md2_flexion"}


@pytest.fixture(scope="module")
def host():
    return mujoco.MjModel.from_xml_path(str(shared_path("external", "myo_sim", "hand", "myohand.xml")))


@pytest.fixture(scope="module")
def mounted(host):
    return mounted_spec(INDEX).compile()


def _by_name(model, kind: str, count: int):
    return {getattr(model, kind)(i).name: getattr(model, kind)(i) for i in range(count)}


def test_the_host_keeps_every_joint_muscle_and_tendon_unchanged(host, mounted):
    joints, joints_after = _by_name(host, "joint", host.njnt), _by_name(mounted, "joint", mounted.njnt)
    assert set(joints) == set(joints_after)          # strapped: the module adds no joint
    for name, joint in joints.items():
        after = joints_after[name]
        for field in ("range", "stiffness", "damping", "armature", "pos", "axis", "qpos0", "qpos_spring"):
            assert np.array_equal(getattr(joint, field), getattr(after, field)), (name, field)
    actuators = _by_name(host, "actuator", host.nu)
    after = _by_name(mounted, "actuator", mounted.nu)
    assert set(actuators) <= set(after) and set(after) - set(actuators) == {"TFD", "TFP", "TE"}
    for name, actuator in actuators.items():
        for field in ("gainprm", "biasprm", "dynprm", "ctrlrange", "lengthrange", "gear", "trnid"):
            assert np.array_equal(getattr(actuator, field), getattr(after[name], field)), (name, field)
    tendons, tendons_after = _by_name(host, "tendon", host.ntendon), _by_name(mounted, "tendon", mounted.ntendon)
    assert set(tendons_after) - set(tendons) == {"k1", "k2", "k3", "k4", "TFD_path", "TFP_path", "TE_path"}
    for name, tendon in tendons.items():
        for field in ("tendon_stiffness", "tendon_damping", "tendon_lengthspring", "tendon_range", "tendon_num"):
            before, after_ = getattr(host, field)[tendon.id], getattr(mounted, field)[tendons_after[name].id]
            assert np.array_equal(before, after_), (name, field)
    for name in (host.body(i).name for i in range(host.nbody)):
        assert host.body(name).mass == pytest.approx(mounted.body(name).mass, abs=0), name


def test_the_links_follow_the_host_segments_and_the_springs_rest_at_zero_flexion(host, mounted):
    mount, _ = read_mount(INDEX)
    finger = host_finger(host, mount.modules[0], "test")
    data = mujoco.MjData(mounted)
    mujoco.mj_forward(mounted, data)
    design = A.design_for()
    for seg in SEGMENTS:
        link = mounted.body(f"exo_{seg}_link").id
        # strapped at the middle of the host's segment, whatever its length
        mid = finger.joint_pos[seg] + 0.5 * finger.length[seg] * finger.long_axis[seg]
        assert np.allclose(data.xpos[link], mid, atol=1e-9), seg
    assert finger.length["proxph"] == pytest.approx(
        np.linalg.norm(data.xanchor[mounted.joint("pm2_flexion").id] - data.xanchor[mounted.joint("mcp2_flexion").id]))
    # the hinge points sit misalignment_mm dorsal of each joint, the sockets spring_post_mm above them
    for name, seg in (("k2_prox", "midph"), ("k1_prox", "distph")):
        offset = data.site_xpos[mounted.site(name).id] - finger.joint_pos[seg]
        assert np.linalg.norm(offset) == pytest.approx(design.misalignment_mm / 1000, rel=1e-9)
        assert offset @ finger.dorsal[seg] > 0
    for name in ("k1", "k2", "k3"):
        assert data.ten_length[mounted.tendon(name).id] == pytest.approx(design.spring_post_mm / 1000, rel=1e-9)
    assert data.ten_length[mounted.tendon("k4").id] == pytest.approx(design.k4_axial_mm / 1000, rel=1e-9)


def _spring_lengths(model, angles_deg: dict[str, float]) -> dict[str, float]:
    data = mujoco.MjData(model)
    for key, joint in FLEXION.items():
        data.qpos[model.jnt_qposadr[model.joint(joint).id]] = np.deg2rad(angles_deg.get(key, 0.0))
    mujoco.mj_forward(model, data)
    return {k: float(data.ten_length[model.tendon(k).id]) for k in ("k1", "k2", "k3")}


def test_flexion_stretches_a_spring_only_through_the_misalignment(tmp_path):
    """With the hinge offset at zero each spring has one end on its joint's axis: flexing leaves its length
    unchanged; with the offset, flexion stretches it (the springs enter the load path, paper §3.1)."""
    aligned = tmp_path / "aligned.yaml"
    text = INDEX.read_text().replace("../../../shared", str(INDEX.parents[2].parent / "shared"))
    aligned.write_text(text.rstrip() + "\n    design: {misalignment_mm: 0}\n")
    for path, stretches in ((INDEX, True), (aligned, False)):
        model = mounted_spec(path).compile()
        straight = _spring_lengths(model, {})
        flexed = _spring_lengths(model, {"mcp": 45, "pip": 60, "dip": 40})
        for name, joint in (("k3", "mcp"), ("k2", "pip"), ("k1", "dip")):
            change_mm = 1000 * (flexed[name] - straight[name])
            if stretches:
                assert change_mm > 0.5, (path.name, name, change_mm)
            else:
                assert abs(change_mm) < 1e-6, (path.name, name, change_mm)


def test_the_exotendons_flex_and_extend_every_joint_they_cross(mounted):
    data = mujoco.MjData(mounted)
    for joint in FLEXION.values():
        data.qpos[mounted.jnt_qposadr[mounted.joint(joint).id]] = np.deg2rad(30)
    mujoco.mj_forward(mounted, data)
    jac = np.zeros((mounted.ntendon, mounted.nv))
    mujoco.mju_sparse2dense(jac, data.ten_J, mounted.ten_J_rownnz, mounted.ten_J_rowadr, mounted.ten_J_colind)
    for name, pulleys in A.EXOTENDON_PULLEYS_M.items():
        row = jac[mounted.tendon(f"{name}_path").id]
        for seg in pulleys:
            joint = FLEXION[{"proxph": "mcp", "midph": "pip", "distph": "dip"}[seg]]
            arm = row[mounted.jnt_dofadr[mounted.joint(joint).id]]
            # a flexing cable (TFD, TFP: palmar) shortens with flexion, dl/dq < 0; the extending TE lengthens
            assert np.sign(arm) == -A.EXOTENDON_SIDE[name], (name, joint, arm)
            assert 1e-3 < abs(arm) < 0.03, (name, joint, arm)


def test_four_modules_each_with_their_own_springs_and_cables(host):
    model = mounted_spec(FOUR).compile()
    for prefix in ("", "middle_", "ring_", "little_"):
        for part in ("k1", "k2", "k3", "k4", "TFD_path", "TFP_path", "TE_path"):
            assert model.tendon(prefix + part) is not None
        assert model.actuator(prefix + "TFD").gainprm[2] == pytest.approx(A.design_for().exotendon_f0_N)
    assert model.nu == host.nu + 12 and model.njnt == host.njnt


def test_a_mount_file_with_a_wrong_name_is_one_line_naming_the_field(tmp_path):
    shared_path("external", "myo_sim", "hand", "myohand.xml")
    bad = tmp_path / "bad.yaml"
    text = INDEX.read_text().replace("../../../shared", str(INDEX.parents[2].parent / "shared"))
    bad.write_text(text.replace("md2_flexion", "md9_flexion"))
    with pytest.raises(ModelError, match=r"modules\.0.*joints\.dip.*md9_flexion"):
        mounted_spec(bad)
    bad.write_text(text.replace("segments:", "segmnts:"))
    with pytest.raises(SpecError, match=r"bad\.yaml: unknown key 'modules\.0\.segmnts'"):
        mounted_spec(bad)


def test_the_healthy_motion_on_the_hand_with_its_index_module_tracks_with_the_springs_loaded():
    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.sim.trial import run_trial

    shared_path("external", "myo_sim", "hand", "myohand.xml")
    m = run_trial(load_trial(CONFIGS / "examples" / "myohand_index_exo.yaml"), want_series=False).metrics
    assert m["status"] == "ok", m["reason"]
    for joint in ("mcp2_flexion", "pm2_flexion", "md2_flexion"):
        assert m[f"rms_deg_{joint}"] <= 2.5, joint
    assert m["reserve_ratio"] <= 0.1
    assert min(m[f"peak_spring_force_N_{k}"] for k in ("k1", "k2", "k3", "k4")) > 0
    assert m["mean_exotendon_force_N"] > 0 and m["limit_torque_share"] < 0.01


def test_a_fingers_trial_runs_on_the_host_in_the_hosts_names():
    """configs/healthy.yaml names the finger's joints and muscles; on a mount file with roles it is translated
    into the host's names (motion, coupling, held joints, summaries) and runs as the host's own trial does;
    its metrics also carry the finger's names (rms_deg_mcp beside rms_deg_mcp2_flexion)."""
    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.sim.trial import run_trial

    shared_path("external", "myo_sim", "hand", "myohand.xml")
    short = ["trajectory.duration_s=1"]
    finger = run_trial(load_trial(CONFIGS / "healthy.yaml", short + [f"model={INDEX}"]), want_series=False)
    host = run_trial(load_trial(CONFIGS / "examples" / "myohand_index_exo.yaml", short), want_series=False)
    for role, joint in FLEXION.items():
        # the same motion (DIP's ratio 0.6666667 in healthy.yaml, 0.6667 in the example)
        assert finger.metrics[f"rms_deg_{joint}"] == pytest.approx(host.metrics[f"rms_deg_{joint}"], rel=1e-3)
        assert finger.metrics[f"rms_deg_{role}"] == finger.metrics[f"rms_deg_{joint}"]
    assert finger.metrics["mean_force_N_FDSI"] == finger.metrics["mean_force_N_FDS2"]
    # Eqs. 7-8 over the finger's four muscles, not the hand's 39
    four = [finger.metrics[f"mean_force_N_{m}"] for m in ("FDS2", "FDP2", "EDC2", "EIP")]
    assert finger.metrics["mean_muscle_force_N"] == pytest.approx(np.mean(four), rel=1e-12)
    assert finger.spec.trajectory.joints["mcp2_flexion"].offset_deg == pytest.approx(40.0)   # 10 deg off the stop


def test_translate_renames_every_field_that_names_a_finger_joint_or_muscle():
    from fingerexo_cli.model.hosted import translate_trial

    roles = {"joints": {"mcp": "J1", "pip": "J2", "dip": "J3"}, "muscles": {"FDSI": "M1"},
             "held_deg": {"wrist": 0.0}, "rest_offset_deg": {"mcp": 5.0}}
    data = {"trajectory": {"joints": {"mcp": {"amplitude_deg": 30}, "pip": {"amplitude_deg": 20, "offset_deg": 25}},
                           "coupled": {"dip": {"source": "pip", "ratio": 0.5}}, "held_deg": {"exo_prox": 0}},
            "cmc": {"weights": {"mcp": 10}, "reserve_joints": ["pip"]}, "joints": {"dip": {"stiffness_scale": 2}},
            "muscles": {"FDSI": {"f0_scale": 0.5}}, "excitation_bounds": {"FDSI": [0, 0.05]}}
    out = translate_trial(data, roles)
    assert out["trajectory"]["joints"] == {"J1": {"amplitude_deg": 30, "offset_deg": 35.0},
                                           "J2": {"amplitude_deg": 20, "offset_deg": 25}}
    assert out["trajectory"]["coupled"] == {"J3": {"source": "J2", "ratio": 0.5}}
    assert out["trajectory"]["held_deg"] == {"exo_prox": 0, "wrist": 0.0}
    unset = translate_trial({"trajectory": {"joints": {"mcp": {"amplitude_deg": 30}}}}, roles)["trajectory"]
    assert unset["held_deg"] == {"exo_prox": 0.0, "exo_mid": 0.0, "exo_dist": 0.0, "wrist": 0.0}   # the default
    assert out["cmc"] == {"weights": {"J1": 10}, "reserve_joints": ["J2"]}
    assert out["joints"] == {"J3": {"stiffness_scale": 2}} and out["muscles"] == {"M1": {"f0_scale": 0.5}}
    assert out["excitation_bounds"] == {"M1": [0, 0.05]}
    assert out["aggregate_joints"] == ["J1", "J2", "J3"] and out["aggregate_muscles"] == ["M1"]
    assert data["trajectory"]["joints"]["mcp"] == {"amplitude_deg": 30}      # the input is not changed


def test_the_rocking_module_adds_its_strap_hinges_and_the_fingers_trial_holds_them(host):
    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.sim.trial import run_trial

    rocking = MODELS / "hosts" / "myohand_index_exo_rocking.yaml"
    model = mounted_spec(rocking).compile()
    assert model.njnt == host.njnt + 3 and all(model.joint(j).id >= 0 for j in ("exo_prox", "exo_mid", "exo_dist"))
    m = run_trial(load_trial(CONFIGS / "healthy.yaml", ["trajectory.duration_s=1", f"model={rocking}"]),
                  want_series=False).metrics
    assert m["status"] == "ok", m["reason"]
    assert max(m[f"rms_deg_{j}"] for j in ("mcp", "pip", "dip")) <= 2.5
    assert 0 < m["exo_angle_metric_deg"] < 30          # the links rock on their straps


def test_a_mount_file_built_twice_in_a_process_gives_the_same_model_and_edits_do_not_leak():
    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.model.build import build_model

    shared_path("external", "myo_sim", "hand", "myohand.xml")
    trial = CONFIGS / "examples" / "myohand_index_exo.yaml"
    first = build_model(load_trial(trial, ["k3=900"])).model
    second = build_model(load_trial(trial)).model                # the cached spec, copied: k3 as shipped
    again = build_model(load_trial(trial, ["k3=900"])).model
    k3 = first.tendon("k3").id
    assert first.tendon_stiffness[k3] == 900 and second.tendon_stiffness[k3] == A.HEALTHY_SPRINGS_N_PER_M["k3"]
    for field in ("actuator_gainprm", "tendon_stiffness", "body_mass", "site_pos", "actuator_lengthrange"):
        assert np.array_equal(getattr(first, field), getattr(again, field)), field
