"""The diagnosis says whether the library explains the data: ``explained`` only when every channel's
held-out gap is within EXPLAINED_FACTOR x the noise floor after the augmentation, ``none`` when the nominal
model already is, ``partial`` (with the channels and where) otherwise."""

from __future__ import annotations


import numpy as np
import pytest

from fingerexo_cli.io.measured import write_measured
from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.run import EXPLAINED_FACTOR, run_diagnose, verdict_of
from fingerexo_cli.workflows.diagnose.selection import at_limits
from fingerexo_cli.workflows.diagnose.synth import synthesize
from tests.workflows.diagnose.test_identify_independent import EXO, edited_rig, rig_text

NOISE = 0.003        # rad


def _report(gaps_after: dict[str, float], effects: list[dict]) -> dict:
    band = [{"from_rad": 0.0, "to_rad": 0.3, "rms_rad": 0.01}, {"from_rad": 0.3, "to_rad": 0.6, "rms_rad": 0.03},
            {"from_rad": 0.6, "to_rad": 0.9, "rms_rad": 0.02}]
    channels = {j: {"by_trial_part_rms_rad": [0.01, 0.02, 0.04], "by_angle_range": band} for j in gaps_after}
    return {"noise_sd_rad": NOISE, "gap_per_channel_after": gaps_after, "effect": effects,
            "where_after": {"channels": channels}}


def test_within_the_noise_floor_on_every_channel_is_explained_when_effects_were_named():
    edge = EXPLAINED_FACTOR * NOISE
    out = verdict_of(_report({"mcp": 0.5 * edge, "dip": 0.999 * edge}, [{"name": "joint_damping", "location": "mcp"}]))
    assert out["verdict"] == "explained" and out["unexplained"] == []


def test_within_the_noise_floor_without_any_effect_is_none():
    out = verdict_of(_report({"mcp": NOISE, "dip": NOISE}, []))
    assert out["verdict"] == "none" and "nothing to explain" in out["verdict_reason"]


def test_a_nominal_model_within_the_floor_is_none_even_where_an_effect_was_named_in_report_and_matrix():
    """One rule (:func:`.verify.verdict_label`) for the report and the matrix: nothing to explain is
    ``none``, whatever the search named."""
    from types import SimpleNamespace

    from fingerexo_cli.workflows.diagnose.matrix import verdict

    edge = EXPLAINED_FACTOR * NOISE
    effects = [{"name": "joint_damping", "location": "mcp", "parameters": {"c_Nms": 1e-3, "exponent": 1.0}}]
    cases = {"none": ({"mcp": 0.9 * edge}, {"mcp": 0.5 * edge}), "explained": ({"mcp": 3 * edge}, {"mcp": 0.5 * edge}),
             "partial": ({"mcp": 3 * edge}, {"mcp": 1.2 * edge})}
    for expected, (before, after) in cases.items():
        report = _report(after, effects) | {"gap_per_channel_before": before}
        d = SimpleNamespace(judged_rms_before=before, judged_rms_after=after, noise_sd_rad=NOISE, distinguishable=True,
                            effects=[EffectInstance(e["name"], e["location"], e["parameters"]) for e in effects])
        assert verdict_of(report)["verdict"] == verdict(d) == expected


@pytest.mark.parametrize("effects", [[], [{"name": "joint_offset", "location": "pip"}]])
def test_one_channel_above_the_floor_is_partial_whatever_was_named(effects):
    edge = EXPLAINED_FACTOR * NOISE
    out = verdict_of(_report({"mcp": 0.5 * edge, "pip": 1.01 * edge}, effects))
    assert out["verdict"] == "partial"
    assert [u["channel"] for u in out["unexplained"]] == ["pip"]
    assert out["unexplained"][0]["worst_trial_part"] == "end"
    assert out["unexplained"][0]["worst_angle_range_rad"] == [0.3, 0.6]
    assert "no effect of the library closes it" in out["verdict_reason"]


def lateral_band(spec) -> None:
    """A PIP-DIP coupling spring (as the extensor's lateral bands couple the two joints): a fixed tendon
    q_pip - q_dip with 0.02 N m/rad, which no effect of the library can express."""
    band = spec.add_tendon(name="lateral_band", stiffness=[0.02, 0, 0])
    band.wrap_joint("pip", 1.0)
    band.wrap_joint("dip", -1.0)


def test_an_effect_outside_the_library_is_reported_partial_not_as_the_answer(tmp_path):
    truth = edited_rig(lateral_band)
    nominal = tmp_path / "rig.xml"
    nominal.write_text(rig_text())
    trials = [write_measured(tmp_path / f"t{s}.csv", synthesize(truth, EXO, 3.0, noise_deg=0.2, seed=s))
              for s in (11, 12, 13)]
    report = run_diagnose(nominal, trials[:2], trials[2:], tmp_path / "out")
    assert report["verdict"] == "partial", report["verdict_reason"]
    assert {"pip", "dip"} <= {u["channel"] for u in report["unexplained"]}
    worst = max(report["unexplained"], key=lambda u: u["gap_rad"])
    assert worst["gap_rad"] > 3 * EXPLAINED_FACTOR * report["noise_sd_rad"]
    assert np.rad2deg(report["gap_after"]) > 1.0          # far from closed, whatever the best candidate did
    stored = (tmp_path / "out" / "report.json").read_text()
    assert '"verdict": "partial"' in stored


def test_effects_that_close_the_gap_but_are_not_told_from_their_runner_up_are_ambiguous_not_explained():
    """The confident wrong name of the hidden-case matrix: the gap closed to the noise, but the runner-up
    0.3 noise SDs behind. The verdict says the data cannot decide, with the alternative and the trial
    that would."""
    edge = EXPLAINED_FACTOR * NOISE
    report = _report({"mcp": 0.5 * edge, "pip": 0.5 * edge}, [{"name": "passive_muscle_scale", "location": "FDPI"}])
    report |= {"distinguishable": False, "steps": [
        {"step": 1, "significant": True, "best": {"name": "passive_muscle_scale", "location": "FDPI"},
         "runner_up": {"name": "tendon_friction", "location": "TFD", "z_behind": 0.3}, "distinguishable": False}]}
    out = verdict_of(report)
    assert out["verdict"] == "ambiguous"
    [alt] = out["alternatives"]
    assert alt["named"] == "passive_muscle_scale@FDPI" and alt["alternative"] == "tendon_friction@TFD"
    assert "TFD" in alt["to_tell_apart"] and "FDPI" in alt["to_tell_apart"]
    assert "do not tell passive_muscle_scale@FDPI from tendon_friction@TFD (0.3 noise SDs behind)" in out["verdict_reason"]
    report["distinguishable"] = True
    assert verdict_of(report)["verdict"] == "explained"


def test_what_tells_two_effects_apart_follows_what_their_forces_depend_on():
    from fingerexo_cli.workflows.diagnose.ambiguity import to_tell_apart

    same_place = to_tell_apart({"name": "joint_damping", "location": "pip"}, {"name": "nonlinear_passive_stiffness",
                                                                             "location": "pip"})
    assert "another speed" in same_place and "speed" in same_place and "angle" in same_place
    apart = to_tell_apart({"name": "joint_damping", "location": "pip"}, {"name": "joint_damping", "location": "dip"})
    assert "moves pip while dip is still" in apart


def test_a_named_effect_whose_fit_sits_on_a_limit_of_its_range_is_partial_not_explained():
    """A 50 ms tension delay on the default patient, 1 deg noise (block (d)), was closed by two power-law
    dampings, each at the library's largest exponent (1.5): the fit asked for more than the form allows.
    Within the noise floor, such a fit is partial, and says which parameter sits where; a limit at a
    neutral value (an effect off, a nested form at its base) is not counted."""
    edge = EXPLAINED_FACTOR * NOISE
    pinned = [{"name": "joint_damping", "location": "dip", "parameters": {"c_Nms": 4.4e-4, "exponent": 1.4999999}}]
    out = verdict_of(_report({"mcp": 0.5 * edge, "dip": 0.5 * edge}, pinned))
    assert out["verdict"] == "partial" and out["at_limits"] == ["joint_damping at dip: exponent = 1.5 on its limit 1.5"]
    assert "asks for more than the library's form allows" in out["verdict_reason"]
    inside = [{"name": "joint_damping", "location": "dip", "parameters": {"c_Nms": 4.4e-4, "exponent": 1.3}}]
    assert verdict_of(_report({"mcp": 0.5 * edge}, inside))["verdict"] == "explained"
    assert at_limits([EffectInstance("joint_damping", "mcp", {"c_Nms": 0.0, "exponent": 0.3})]) == [
        "joint_damping at mcp: exponent = 0.3 on its limit 0.3"]
    assert at_limits([EffectInstance("coulomb_friction_stribeck", "dip", {"f_Nm": 1e-3, "ratio": 1.0,
                                                                          "v_s_rad_s": 0.3})]) == []
    assert at_limits([EffectInstance("nonlinear_passive_stiffness", "mcp", {"k_ext_Nm": 0.01, "k_flex_Nm": 0.0,
                                                                            "width_rad": 1.0})]) == [
        "nonlinear_passive_stiffness at mcp: width_rad = 1 on its limit 1"]
