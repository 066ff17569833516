"""Each effect of the library acts as its docstring says (physics, not just that it runs), and the
augmented model carries it: as MJCF attributes, or listed and applied by fingerexo's passive callback."""

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model import anatomy as A
from fingerexo_cli.model.augment import PassiveEffects, listed_effects, write_augmented
from fingerexo_cli.model.effects import LIBRARY, EffectInstance, make_plan, parse_effects
from fingerexo_cli.workflows.diagnose.matrix import CASES
from fingerexo_cli.workflows.diagnose.replay import replay_measured
from fingerexo_cli.workflows.diagnose.screen import context_from_trials, screen
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.errors import SpecError
from fingerexo_cli.model.build import load_model
from fingerexo_cli.model.generate import exo_model_text
from fingerexo_cli.workflows.diagnose.matrix import rig_model
from tests.conftest import MODELS

EXO = ["TFD", "TFP", "TE"]


@pytest.fixture(scope="module")
def model():
    return load_model(MODELS / "finger_exo.xml")


@pytest.fixture(scope="module")
def trial(model):
    return synthesize(model, EXO, duration_s=4.0, seed=5)


@pytest.fixture(scope="module")
def rocking():
    """The topology whose exo links rock on strap hinges (interface compliance acts there), at its priors."""
    return rig_model()


def test_library_has_the_issues_effects_each_with_bounds_units_and_locations(model, rocking):
    wanted = {"nonlinear_passive_stiffness", "joint_damping", "coulomb_friction", "tendon_friction",
              "actuator_inertia", "interface_compliance", "joint_offset", "segment_mass", "sensor_offset",
              "cable_slack", "passive_muscle_scale"}
    assert wanted <= set(LIBRARY)
    for effect in LIBRARY.values():
        assert effect.locations(model, EXO) or effect.locations(rocking, EXO), effect.name
        for p in effect.params:
            assert p.lo <= p.typical <= p.hi and p.unit
    assert {c.name for c in CASES} == set(LIBRARY)


def test_nominal_plan_leaves_the_model_and_the_replay_unchanged(model, trial):
    plan = make_plan(model, EXO, [])
    a = replay_measured(plan, trial, EXO).angle_rad
    b = replay_measured(model, trial, EXO).angle_rad
    for j in a:
        np.testing.assert_array_equal(a[j], b[j])
    make_plan(model, EXO, [EffectInstance("joint_damping", "pip", {"c_Nms": 1.0, "exponent": 1.0})])
    assert model.dof_damping[model.jnt_dofadr[model.joint("pip").id]] < 1e-3      # the copy was edited


def test_sensor_offset_shifts_only_its_channel_by_exactly_the_offset(model, trial):
    """The physics is unchanged: once the start (from the offset reading) has died out, the channel
    reads the nominal angle plus the offset and the others read the nominal angles."""
    offset = 0.05
    shifted = replay_measured(make_plan(model, EXO, [EffectInstance("sensor_offset", "pip", {"offset_rad": offset})]), trial, EXO)
    nominal = replay_measured(model, trial, EXO)
    late = trial.time_s > 2.0
    for j in nominal.angle_rad:
        expected = offset if j == "pip" else 0.0
        np.testing.assert_allclose((shifted.angle_rad[j] - nominal.angle_rad[j])[late], expected, atol=1e-4)


def test_cable_slack_acts_like_a_lower_tension(model, trial):
    """Slack T0 in TE: the same as measuring max(T - T0, 0) on a slack-free rig."""
    slack = 0.4
    with_slack = replay_measured(make_plan(model, EXO, [EffectInstance("cable_slack", "TE", {"slack_N": slack})]), trial, EXO)
    lower = type(trial)(trial.path, trial.time_s, dict(trial.tension_N) | {"TE": np.maximum(trial.tension_N["TE"] - slack, 0)},
                        {}, trial.angle_rad)
    direct = replay_measured(model, lower, EXO)
    for j in direct.angle_rad:
        np.testing.assert_allclose(with_slack.angle_rad[j], direct.angle_rad[j], atol=5e-4)  # clip, then interpolate
    # less extensor tension: the finger sits more flexed on average (0.5 deg at DIP on the calibrated
    # finger, whose passive loads are ~10x the 0.4 N taken from TE's)
    assert np.mean(with_slack.angle_rad["dip"]) > np.mean(replay_measured(model, trial, EXO).angle_rad["dip"]) + np.deg2rad(0.25)


def test_damping_and_friction_slow_the_joint_and_dissipate(model, trial):
    nominal = replay_measured(model, trial, EXO)
    speed0 = np.mean(np.abs(nominal.velocity_rad_s["mcp"]))
    for inst in (EffectInstance("joint_damping", "mcp", {"c_Nms": 3e-3, "exponent": 1.0}),
                 EffectInstance("joint_damping", "mcp", {"c_Nms": 3e-3, "exponent": 0.5}),
                 EffectInstance("coulomb_friction", "mcp", {"f_Nm": 2e-3})):
        slowed = replay_measured(make_plan(model, EXO, [inst]), trial, EXO)
        assert np.mean(np.abs(slowed.velocity_rad_s["mcp"])) < 0.97 * speed0, inst


def test_tendon_friction_loses_force_in_both_directions(model, trial):
    """Friction opposes sliding: TFP (a flexor) flexes MCP less while pulling in, and lets go of it
    less quickly while paying out: the MCP excursion shrinks."""
    nominal = replay_measured(model, trial, EXO).angle_rad["mcp"]
    rubbed = replay_measured(make_plan(model, EXO, [EffectInstance("tendon_friction", "TFP", {"mu": 0.3})]), trial, EXO).angle_rad["mcp"]
    assert np.ptp(rubbed[100:]) < 0.95 * np.ptp(nominal[100:])


def test_reflected_inertia_lowers_the_joints_natural_frequency(model, trial):
    """Armature adds to the mass matrix diagonal at its dof only."""
    import mujoco

    plan = make_plan(model, EXO, [EffectInstance("actuator_inertia", "mcp", {"inertia_kgm2": 2e-4})])
    mass = []
    for m in (model, plan.model):
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        mass.append(full)
    added = mass[1] - mass[0]
    dof = model.jnt_dofadr[model.joint("mcp").id]
    assert added[dof, dof] == pytest.approx(2e-4) and np.abs(np.delete(added.ravel(), dof * model.nv + dof)).max() < 1e-15


def test_a_stiffer_strap_holds_the_exoskeleton_link(rocking):
    trial = synthesize(rocking, EXO, duration_s=4.0, seed=5)
    nominal = replay_measured(rocking, trial, EXO)
    strapped = replay_measured(make_plan(rocking, EXO, [EffectInstance("interface_compliance", "exo_dist", {"k_Nm_per_rad": 0.05})]),
                      trial, EXO)
    assert np.sqrt(np.mean(strapped.angle_rad["exo_dist"] ** 2)) < 0.8 * np.sqrt(np.mean(nominal.angle_rad["exo_dist"] ** 2))


def test_screening_regressors_match_each_effects_own_force(rocking):
    """Linear least squares on the inverse-dynamics residual recovers an effect's parameters from
    noise-free data (the regressors are the effect's force, with the right sign and scale). On the
    strapped and rocking models at their prior design values, the rig the synthetic inputs are sized for
    (synth.BASE_TENSION_N): on the calibrated default the same 1-2 N multisines slam the finger between its
    stops (PIP over its whole 0-120 deg range at up to 30 rad/s) and the stops' forces hide the effect."""
    model = mujoco.MjModel.from_xml_string(exo_model_text(A.Design()))
    for model, inst in ((model, EffectInstance("joint_damping", "pip", {"c_Nms": 1e-3, "exponent": 1.0})),
                        (model, EffectInstance("joint_offset", "mcp", {"delta_rad": 0.1})),
                        (rocking, EffectInstance("interface_compliance", "exo_mid", {"k_Nm_per_rad": 0.02}))):
        trials = [synthesize(model, EXO, duration_s=4.0, seed=s, effects=[inst]) for s in (1, 2)]
        best = screen(context_from_trials(model, trials, EXO))[0]
        assert (best.name, best.location) == (inst.name, inst.location)
        key = LIBRARY[inst.name].params[0].name
        assert best.parameters[key] == pytest.approx(inst.parameters[key], rel=0.1)


def test_augmented_mjcf_reproduces_the_plan_and_lists_what_mjcf_cannot_say(model, trial, tmp_path):
    effects = [EffectInstance("joint_damping", "mcp", {"c_Nms": 2e-3, "exponent": 1.0}),
               EffectInstance("segment_mass", "midph", {"scale": 2.0}),
               EffectInstance("passive_muscle_scale", "FDPI", {"scale": 2.0}),
               EffectInstance("cable_slack", "TE", {"slack_N": 0.3})]
    xml, yml = write_augmented(MODELS / "finger_exo.xml", model, EXO, effects, tmp_path)
    augmented = load_model(xml)
    exo, listed = listed_effects(augmented)
    assert exo == EXO and [e.name for e in listed] == ["cable_slack"]
    assert "fingerexo_effects" in xml.read_text() and "cable_slack" in yml.read_text()
    want = replay_measured(make_plan(model, EXO, effects), trial, EXO).angle_rad
    got = replay_measured(make_plan(augmented, EXO, listed), trial, EXO).angle_rad
    for j in want:
        np.testing.assert_allclose(got[j], want[j], atol=2e-4)   # MJCF text keeps ~6-7 digits


def test_passive_callback_applies_listed_effects_inside_mujocos_step(model, tmp_path):
    """The CMC path: a listed nonlinear joint moment acts through mjcb_passive, and only while installed."""
    import mujoco

    inst = EffectInstance("nonlinear_passive_stiffness", "pip", {"k_ext_Nm": 0.05, "k_flex_Nm": 0.0, "width_rad": 0.3})
    xml, _ = write_augmented(MODELS / "finger_exo.xml", model, EXO, [inst], tmp_path)
    m = load_model(xml)
    d = mujoco.MjData(m)
    dof = m.jnt_dofadr[m.joint("pip").id]
    mujoco.mj_forward(m, d)
    without = d.qfrc_passive[dof]
    with PassiveEffects(m):
        mujoco.mj_forward(m, d)
        inside = d.qfrc_passive[dof]
    mujoco.mj_forward(m, d)
    assert inside - without == pytest.approx(0.05, rel=1e-6)       # at q = q_lo the moment is k_ext
    assert d.qfrc_passive[dof] == pytest.approx(without)
    # the cubic form: -k3 (q - q_s)^3 about the joint's resting angle, through the same callback
    cubic = EffectInstance("nonlinear_passive_stiffness_cubic", "pip", {"k3_Nm_per_rad3": 0.02})
    xml, _ = write_augmented(MODELS / "finger_exo.xml", model, EXO, [cubic], tmp_path / "cubic")
    m = load_model(xml)
    d = mujoco.MjData(m)
    qadr = m.jnt_qposadr[m.joint("pip").id]
    d.qpos[qadr] = m.qpos_spring[qadr] + 0.8
    mujoco.mj_forward(m, d)
    without = d.qfrc_passive[dof]
    with PassiveEffects(m):
        mujoco.mj_forward(m, d)
        inside = d.qfrc_passive[dof]
    assert inside - without == pytest.approx(-0.02 * 0.8**3, rel=1e-6)


def test_command_line_effects_are_checked(model):
    got = parse_effects(["joint_damping"], ["pip"], ["c_Nms=0.002"], model, EXO)
    assert got[0].parameters == {"c_Nms": 0.002}
    for args, message in [((["nope"], ["pip"], []), "unknown effect 'nope'"),
                          ((["joint_damping"], ["TE"], []), "not a location of joint_damping"),
                          ((["joint_damping"], [], []), "one --location per --effect"),
                          ((["joint_damping"], ["pip"], ["c_Nms=1"]), "outside"),
                          ((["joint_damping"], ["pip"], ["mu=1"]), "matches 0 of the effects")]:
        with pytest.raises(SpecError, match=message):
            parse_effects(*args, model, EXO)


def test_fingerexo_run_accepts_an_augmented_model_and_feels_its_listed_effect(model, tmp_path):
    """A CMC trial on an augmented model: the listed PIP extension-end moment pushes PIP into flexion near
    0 deg, where the motion starts and ends: the finger's extensors must hold PIP against it, so EDCI and
    EIP pull more on average (measured on the default patient: +13 % and +14 %; on the earlier default,
    whose FDSI flexed PIP actively, the moment took over FDSI's work instead: FDSI -9 %)."""
    from fingerexo_cli.config.trial import TrialSpec
    from fingerexo_cli.sim.trial import run_trial

    inst = EffectInstance("nonlinear_passive_stiffness", "pip", {"k_ext_Nm": 0.03, "k_flex_Nm": 0.0, "width_rad": 0.3})
    xml, _ = write_augmented(MODELS / "finger_exo.xml", model, EXO, [inst], tmp_path)
    base = {"trajectory": {"duration_s": 1.5, "frequency_hz": 0.25, "joints": {"mcp": {"amplitude_deg": 30.0},
                                                                             "pip": {"amplitude_deg": 37.5}},
                           "coupled": {"dip": {"source": "pip", "ratio": 0.6666667}}}}
    nominal = run_trial(TrialSpec(model=MODELS / "finger_exo.xml", **base), want_series=False).metrics
    augmented = run_trial(TrialSpec(model=xml, **base), want_series=False).metrics
    assert nominal["status"] == "ok" and augmented["status"] == "ok", augmented.get("reason")
    for extensor in ("EDCI", "EIP"):
        assert augmented[f"mean_force_N_{extensor}"] > nominal[f"mean_force_N_{extensor}"] * 1.05, extensor


# --- the second functional forms ----------------------------------------------------------------------

def test_a_sensor_gain_error_reads_the_angle_scaled_and_offset(model, trial):
    """q_measured = (1 + g) q + b: once the start (from the reading) has died out, the channel reads
    the nominal angle scaled and offset; the other channels read the nominal angles."""
    b, g = 0.03, 0.08
    read = replay_measured(make_plan(model, EXO, [EffectInstance("sensor_offset_gain", "pip", {"offset_rad": b, "gain": g})]),
                           trial, EXO)
    nominal = replay_measured(model, trial, EXO)
    late = trial.time_s > 2.0
    for j in nominal.angle_rad:
        expected = (1 + g) * nominal.angle_rad[j] + b if j == "pip" else nominal.angle_rad[j]
        np.testing.assert_allclose(read.angle_rad[j][late], expected[late], atol=2e-4)


def test_slack_taken_up_gradually_acts_like_its_lower_tension(model, trial):
    """Smooth slack T1 in TE: the same as measuring T - T1 (1 - e^(-T/T1)) on a slack-free rig, which
    lies between the tension and the dead zone's max(T - T1, 0)."""
    t1 = 0.4
    smooth = replay_measured(make_plan(model, EXO, [EffectInstance("cable_slack_smooth", "TE", {"slack_N": t1})]), trial, EXO)
    felt = trial.tension_N["TE"] - t1 * (1 - np.exp(-trial.tension_N["TE"] / t1))
    assert np.all(felt <= trial.tension_N["TE"]) and np.all(felt >= np.maximum(trial.tension_N["TE"] - t1, 0))
    lower = type(trial)(trial.path, trial.time_s, dict(trial.tension_N) | {"TE": felt}, {}, trial.angle_rad)
    direct = replay_measured(model, lower, EXO)
    for j in direct.angle_rad:
        np.testing.assert_allclose(smooth.angle_rad[j], direct.angle_rad[j], atol=5e-4)


def test_a_strap_with_free_play_pushes_only_beyond_the_play(rocking):
    """The dead-band strap's moment is zero within +-delta of the rest angle and the linear strap's
    moment less k delta beyond; on a trial it holds the link less than the strap without play."""
    k, play = 0.05, 0.04
    plan = make_plan(rocking, EXO, [EffectInstance("interface_compliance_deadband", "exo_dist",
                                                   {"k_Nm_per_rad": k, "play_rad": play})])
    dof, adr = rocking.jnt_dofadr[rocking.joint("exo_dist").id], rocking.jnt_qposadr[rocking.joint("exo_dist").id]
    for x, expected in ((0.5 * play, 0.0), (-0.9 * play, 0.0), (3 * play, -k * 2 * play), (-2 * play, k * play)):
        qpos, qfrc = rocking.qpos0.copy(), np.zeros(rocking.nv)
        qpos[adr] = rocking.qpos_spring[adr] + x
        plan.add_passive_moments(qpos, qfrc)
        assert qfrc[dof] == pytest.approx(expected, abs=1e-15) and np.count_nonzero(qfrc) <= 1
    trial = synthesize(rocking, EXO, duration_s=4.0, seed=5)
    rms = {}
    for name, inst in {"free": None, "play": plan,
                       "tight": make_plan(rocking, EXO, [EffectInstance("interface_compliance", "exo_dist", {"k_Nm_per_rad": k})])}.items():
        rms[name] = np.sqrt(np.mean(replay_measured(inst or rocking, trial, EXO).angle_rad["exo_dist"] ** 2))
    assert rms["tight"] < rms["play"] < rms["free"], rms


def test_a_moved_centre_of_mass_scales_the_segments_own_gravity_moment_like_its_mass(model):
    """Moving the centre of mass by d along the line from its joint scales that body's gravitational
    moment about its own joint by (r + d) / r: at rest, the same as scaling its mass by that ratio."""
    import mujoco

    body = "midph"
    b = model.body(body).id
    r = float(np.linalg.norm(model.body_ipos[b]))
    d = 0.004
    dof = model.jnt_dofadr[model.body_jntadr[b]]
    bias = []
    for inst in (EffectInstance("segment_mass_com", body, {"scale": 1.0, "com_shift_m": d}),
                 EffectInstance("segment_mass", body, {"scale": (r + d) / r}), None):
        m = make_plan(model, EXO, [inst] if inst else []).model
        data = mujoco.MjData(m)
        data.qpos[:] = model.qpos0 + 0.3
        mujoco.mj_forward(m, data)
        bias.append(data.qfrc_bias[dof])
    assert bias[0] - bias[2] == pytest.approx(bias[1] - bias[2], rel=1e-9)
    assert abs(bias[0] - bias[2]) > 1e-3 * abs(bias[2])


def test_a_shifted_passive_curve_sets_in_earlier_and_with_no_shift_is_the_scaled_one(model):
    """The passive force of FDPI at a stretched pose: larger with the curve moved to shorter lengths
    (delta > 0); with delta = 0 the shift form is the scale form exactly."""
    import mujoco

    a = model.actuator("FDPI").id
    force = {}
    for key, inst in {"nominal": None, "scale": EffectInstance("passive_muscle_scale", "FDPI", {"scale": 2.0}),
                      "shift0": EffectInstance("passive_muscle_shift", "FDPI", {"scale": 2.0, "shift": 0.0}),
                      "shift": EffectInstance("passive_muscle_shift", "FDPI", {"scale": 2.0, "shift": 0.05})}.items():
        m = make_plan(model, EXO, [inst] if inst else []).model
        data = mujoco.MjData(m)
        data.qpos[[m.joint(j).qposadr[0] for j in ("mcp", "pip", "dip")]] = -0.2      # extended: flexors stretched
        mujoco.mj_forward(m, data)
        force[key] = data.actuator_force[a]                 # no activation: the passive force alone
    assert force["nominal"] < 0
    assert force["shift0"] == pytest.approx(force["scale"], rel=1e-12)
    assert force["shift"] < force["scale"] < force["nominal"]        # muscle forces pull: negative


@pytest.mark.parametrize("inst", [
    EffectInstance("interface_compliance_deadband", "exo_mid", {"k_Nm_per_rad": 0.05, "play_rad": 0.03}),
    EffectInstance("segment_mass_com", "midph", {"scale": 4.0, "com_shift_m": 0.006}),
    EffectInstance("sensor_offset_gain", "mcp", {"offset_rad": 0.05, "gain": 0.1}),
    EffectInstance("cable_slack_smooth", "TE", {"slack_N": 0.5}),
    EffectInstance("passive_muscle_shift", "FDPI", {"scale": 4.0, "shift": 0.03})], ids=lambda i: i.name)
def test_each_second_forms_inverse_dynamics_force_is_what_it_adds_to_the_trials(rocking, inst):
    """Effect.tau (what a named form takes off the residual before the next step's screening) against
    the inverse-dynamics residual of noise-free trials with that form hidden: most of it, right sign."""
    trials = [synthesize(rocking, EXO, duration_s=3.0, noise_deg=0.0, seed=s, effects=[inst]) for s in (1, 2)]
    ctx = context_from_trials(rocking, trials, EXO)
    tau = inst.effect.tau(ctx, inst.location, inst.effect.defaults() | inst.parameters)
    w = ctx.weight
    before = np.sum((ctx.residual * w) ** 2)
    after = np.sum(((ctx.residual - tau) * w) ** 2)
    assert after < 0.1 * before, (after / before)
