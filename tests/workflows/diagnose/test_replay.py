"""The per-step replay loop: its fast paths give the numbers of the effects' own formulas."""

import numpy as np
import pytest

from fingerexo_cli.model.effects import EffectInstance, make_plan
from fingerexo_cli.workflows.diagnose.replay import replay_measured
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.workflows.diagnose.matrix import rig_model

EXO = ["TFD", "TFP", "TE"]
STIFFNESS = EffectInstance("nonlinear_passive_stiffness", "pip", {"k_ext_Nm": 0.015, "k_flex_Nm": 0.015, "width_rad": 0.3})


@pytest.fixture(scope="module")
def model():
    return rig_model()


@pytest.mark.parametrize("effects", [[STIFFNESS],
                                     [STIFFNESS, EffectInstance("interface_compliance_deadband", "exo_mid",
                                                                {"k_Nm_per_rad": 0.03, "play_rad": 0.05})]])
def test_the_passive_moments_fast_path_replays_what_the_general_formula_does(model, effects):
    """Double-exponential and dead-band moments take the loop's scalar path; beside a cubic term of zero
    stiffness (which adds nothing) the general one (:meth:`Plan.add_passive_moments`): the same angles, to
    the last bit, and different from the nominal model's."""
    trial = synthesize(model, EXO, 2.0, seed=3, effects=effects, noise_deg=0.0)
    alone = replay_measured(make_plan(model, EXO, effects), trial, EXO)
    zero_cubic = EffectInstance("nonlinear_passive_stiffness_cubic", "mcp", {"k3_Nm_per_rad3": 0.0})
    general = replay_measured(make_plan(model, EXO, effects + [zero_cubic]), trial, EXO)
    nominal = replay_measured(model, trial, EXO)
    for joint in alone.angle_rad:
        np.testing.assert_array_equal(alone.angle_rad[joint], general.angle_rad[joint])
    assert np.max(np.abs(alone.angle_rad["pip"] - nominal.angle_rad["pip"])) > np.deg2rad(1.0)


@pytest.mark.parametrize("effect", [EffectInstance("tendon_friction", "TFP", {"mu": 0.3}),
                                    EffectInstance("tendon_friction_capstan", "TFP", {"mu_wrap": 0.4})])
def test_tendon_friction_follows_the_capstan_equation_in_both_directions(model, effect):
    """Euler-Eytelwein: friction T (1 - e^-a) while the motor reels the cable in, T (e^a - 1) while the
    finger draws it out (a = mu x wrap; the linear form: mu T both ways)."""
    plan = make_plan(model, EXO, [effect])
    i = EXO.index("TFP")
    tension = np.array([0.0, 2.0, 0.0])
    reel_in = plan.cables.friction_N(tension, np.array([0.0, -0.01, 0.0]))[i]
    draw_out = plan.cables.friction_N(tension, np.array([0.0, 0.01, 0.0]))[i]
    if effect.name == "tendon_friction":
        assert reel_in == pytest.approx(0.6) and draw_out == pytest.approx(0.6)
    else:
        assert reel_in == pytest.approx(2.0 * (1 - np.exp(-0.4)))
        assert draw_out == pytest.approx(2.0 * (np.exp(0.4) - 1))
    assert plan.cables.friction_N(tension, np.array([0.01, 0.01, 0.01]))[[0, 2]].tolist() == [0.0, 0.0]


def test_a_replay_restarted_from_the_measured_state_agrees_stepped_and_rolled_out_and_restarts_on_the_data():
    """Multiple shooting (``segment_s``): the rolled-out path (one ``mujoco.rollout`` per segment) and the
    stepped one (a cubic term of zero stiffness makes the plan per-step, adding nothing) give the same
    angles; on noise-free data with a tendon friction the nominal model lacks, the whole replay is
    degrees off at the restart times while the restarted one sits on the data there; a longer segment than the trial is the replay of the whole trial."""
    from pathlib import Path

    import mujoco

    from fingerexo_cli.workflows.diagnose.run import exotendons_of

    root = Path(__file__).resolve().parents[3]
    model = mujoco.MjModel.from_xml_path(str(root / "models" / "finger_exo.xml"))
    exo = exotendons_of(model)
    trial = synthesize(model, exo, 4.0, seed=12, noise_deg=0.0, input_design="poses", settle_s=1.0,
                       effects=[EffectInstance("tendon_friction", "TFP", {"mu": 0.3})])
    zero_cubic = EffectInstance("nonlinear_passive_stiffness_cubic", "mcp", {"k3_Nm_per_rad3": 0.0})
    rolled = replay_measured(model, trial, exo, segment_s=0.5)
    stepped = replay_measured(make_plan(model, exo, [zero_cubic]), trial, exo, segment_s=0.5)
    whole = replay_measured(model, trial, exo)
    longer = replay_measured(model, trial, exo, segment_s=10.0)
    restart_samples = np.arange(50, len(trial.time_s), 50)
    for joint, measured in trial.angle_rad.items():
        np.testing.assert_allclose(rolled.angle_rad[joint], stepped.angle_rad[joint], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(longer.angle_rad[joint], whole.angle_rad[joint])
        assert np.max(np.abs(rolled.angle_rad[joint][restart_samples] - measured[restart_samples])) < np.deg2rad(0.01)
    whole_off = max(np.max(np.abs(whole.angle_rad[j][restart_samples] - m[restart_samples]))
                    for j, m in trial.angle_rad.items())
    assert whole_off > np.deg2rad(3.0)
