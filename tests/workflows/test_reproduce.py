"""`fingerexo reproduce`: the scorecard's measures on hand-made inputs with known answers, and the whole
command on a small stiffness study (directions the default model must show)."""

import json

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.workflows.reproduce import grid_slopes, score
from tests.conftest import CONFIGS, MODELS, shared_path


def _grid(metric_fn, status_fn=lambda k1, k2, k3, k4: "ok"):
    rows = []
    for k1 in (250, 750):
        for k2 in (250, 750):
            for k3 in (250, 500, 750, 1000):
                for k4 in (250, 550, 800, 1100):
                    row = {"k1": k1, "k2": k2, "k3": k3, "k4": k4, "status": status_fn(k1, k2, k3, k4)}
                    row.update(metric_fn(k1, k2, k3, k4))
                    rows.append(row)
    return pd.DataFrame(rows)


def test_grid_slopes_recover_a_known_plane():
    """metric = 3 + 0.002 k1 - 0.001 k2 + 0.004 k3 + 0.0005 k4: slopes per 1000 N/m are 2, -1, 4, 0.5."""
    grid = _grid(lambda k1, k2, k3, k4: {"m": 3 + 0.002 * k1 - 0.001 * k2 + 0.004 * k3 + 0.0005 * k4})
    slopes = grid_slopes(grid, "m")
    for k, expected in zip(("k1", "k2", "k3", "k4"), (2.0, -1.0, 4.0, 0.5)):
        assert slopes[k] == pytest.approx(expected, abs=1e-9)


def _metrics(jr_k3, jr_k4):
    def fn(k1, k2, k3, k4):
        return {"joint_reaction_N": 20 + jr_k3 * k3 / 1000 + jr_k4 * k4 / 1000 + 0.5 * k1 / 1000,
                "finger_angle_error_deg": 2.0 - 0.5 * k3 / 1000 - 0.1 * k4 / 1000 + 0.4 * np.sin(k3 + k4),
                "exo_angle_metric_deg": 5.0 - (k3 + k4) / 1000 + np.cos(k3 * k4),
                "mean_exotendon_force_N": 10 + 0.3 * k2 / 1000 + (k3 + k4) / 1000}
    return fn


def _trial(jr, exo, mus, err, exo_angle):
    return {"status": "ok", "joint_reaction_N": jr, "mean_exotendon_force_N": exo, "mean_muscle_force_N": mus,
            "finger_angle_error_deg": err, "exo_angle_metric_deg": exo_angle, "mean_muscle_excitation": 0.05,
            "rms_deg_mcp": 1.0, "rms_deg_pip": 1.0, "rms_deg_dip": 1.0, "rms_reaction_N_mcp": 30.0,
            "rms_reaction_N_pip": 20.0, "rms_reaction_N_dip": 10.0}


def test_score_reads_each_direction_from_the_data():
    """Reactions follow k3 (slope 4 > 1) in one grid and k4 (1 < 4) in its mirror; infeasible designs at
    low total stiffness that break k1 <= k2 <= k3 <= k4: the verdicts must follow the data."""
    soft_infeasible = lambda k1, k2, k3, k4: "infeasible" if (k3 < 500 and k4 < 550) else "ok"   # noqa: E731
    healthy = _trial(20.0, 19.0, 8.3, 1.0, 3.0)
    low, high = _trial(20.0, 18.0, 8.0, 1.2, 4.0), _trial(21.0, 19.5, 8.05, 1.0, 3.0)
    by_k3 = {f.key: f for f in score(healthy, low, high, {}, _grid(_metrics(4.0, 1.0), soft_infeasible))}
    by_k4 = {f.key: f for f in score(healthy, high, low, {}, _grid(_metrics(1.0, 4.0)))}
    assert by_k3["reaction_k3_over_k4"].verdict == "holds" and by_k4["reaction_k3_over_k4"].verdict == "departs"
    assert by_k3["reaction_rises"].verdict == "holds" and by_k4["reaction_rises"].verdict == "departs"
    assert by_k3["exotendon_force_rises"].verdict == "holds" and by_k4["exotendon_force_rises"].verdict == "departs"
    assert by_k3["feasible_region_grows"].verdict == "holds" and by_k4["feasible_region_grows"].verdict == "departs"
    assert by_k3["finger_error_k3_over_k4"].verdict == "holds"
    assert by_k3["exo_oscillate_low"].verdict == "holds" and by_k4["exo_oscillate_low"].verdict == "departs"
    assert by_k3["reaction_order"].verdict == "holds"
    assert by_k3["healthy_mean_muscle_force_N"].verdict == "calibrated"
    # every infeasible design here has k1 = 750 > k3 or k2 > k3 for some: the ordering row is computed
    assert by_k3["infeasible_violate_order"].verdict in ("holds", "departs")
    assert by_k4["infeasible_violate_order"].verdict == "departs"       # no infeasible design at all
    # a truncated (infeasible) high design cannot show a direction, whatever its averages say
    failed = dict(high, status="infeasible", reason="tracking error at dip")
    truncated = {f.key: f for f in score(healthy, low, failed, {}, _grid(_metrics(4.0, 1.0)))}
    assert truncated["reaction_rises"].verdict == "departs" and "infeasible" in truncated["reaction_rises"].note
    # k1 and k2 move the reaction by 0.25 N of ~22 N (1.1 %) and the exotendon force by 0.15 / 11 N (1.4 %)
    assert by_k3["k1_k2_load_path"].verdict == "departs"


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """The whole command on a 16-case stiffness study (k at both ends of the paper's ranges)."""
    out = tmp_path_factory.mktemp("reproduce")
    study = out / "small_study.yaml"
    study.write_text(yaml.safe_dump({
        "trial": str(CONFIGS / "healthy.yaml"), "series": "none", "time_limit_s": 120,
        "sweep": {"design": "grid", "parameters": {"k1": [250, 750], "k2": [250, 750], "k3": [250, 1000],
                                                   "k4": [250, 1100]}}}))
    result = CliRunner().invoke(app, ["reproduce", "--out", str(out / "run"), "--study", str(study), "--workers", "2"])
    assert result.exit_code == 0, result.output
    return out / "run", result.output


def test_reproduce_commits_its_folder_whole_and_records_the_committed_paths(reproduced):
    """Written in a staging sibling, swapped in at the end: none is left beside it, and no file inside
    names the staging folder (a manifest's model or study path is true after the commit)."""
    out, _ = reproduced
    assert not [p for p in out.parent.iterdir() if ".staging-" in p.name or ".previous-" in p.name]
    for path in out.rglob("*"):
        if path.is_file() and path.suffix in (".json", ".yaml", ".csv"):
            assert ".staging-" not in path.read_text(), path


def test_reproduce_writes_a_scorecard_with_every_finding(reproduced):
    out, output = reproduced
    card = json.loads((out / "scorecard.json").read_text())
    table = pd.read_csv(out / "scorecard.csv")
    keys = {f["key"] for f in card["findings"]}
    assert keys == set(table["key"])
    for key in ("feasible_region_grows", "infeasible_violate_order", "exo_metric_k3_k4", "finger_error_k3_over_k4",
                "exo_oscillate_low", "reaction_smoother", "reaction_k3_over_k4", "reaction_rises",
                "exotendons_carry_most", "exotendon_force_rises", "muscle_force_flat", "weak_fdsi",
                "weak_fdsi_excitation", "hypertonicity", "imbalance", "contracture", "recovery"):
        assert key in keys, key
    assert set(table["verdict"]) <= {"holds", "departs", "calibrated", "not met"}
    assert "findings:" in output and card["n_designs"] == 16


def test_reproduce_on_the_hand_with_its_index_module_scores_the_same_findings(reproduced, tmp_path):
    """`fingerexo reproduce --model models/hosts/myohand_index_exo.yaml`: the finger's case study on MyoHand's
    index finger with the module (the mount file's roles translate the trials), scored row for row as the
    finger's; the hand's joints track and its experiments run to the end."""
    shared_path("external", "myo_sim", "hand", "myohand.xml")
    study = tmp_path / "small_study.yaml"
    study.write_text(yaml.safe_dump({
        "trial": str(CONFIGS / "healthy.yaml"), "series": "none", "time_limit_s": 300,
        "sweep": {"design": "grid", "parameters": {"k1": [250, 750], "k2": [250, 750], "k3": [250, 1000],
                                                   "k4": [250, 1100]}}}))
    model = MODELS / "hosts" / "myohand_index_exo.yaml"
    result = CliRunner().invoke(app, ["reproduce", "--model", str(model), "--out", str(tmp_path / "run"),
                                      "--study", str(study), "--workers", "2"])
    assert result.exit_code == 0, result.output
    hand = json.loads((tmp_path / "run" / "scorecard.json").read_text())
    finger = json.loads((reproduced[0] / "scorecard.json").read_text())
    assert [f["key"] for f in hand["findings"]] == [f["key"] for f in finger["findings"]]
    assert hand["n_designs"] == 16 and hand["model"].endswith("myohand_index_exo.yaml")
    healthy = pd.read_parquet(tmp_path / "run" / "healthy" / "metrics.parquet").iloc[0]
    assert healthy["status"] == "ok" and max(healthy[f"rms_deg_{j}"] for j in ("mcp", "pip", "dip")) <= 2.5
    assert healthy["reserve_ratio"] <= 0.1
    grid = pd.read_parquet(tmp_path / "run" / "stiffness" / "metrics.parquet")
    assert (grid["status"] == "ok").all()


def _verdicts(out):
    return {f["key"]: f["verdict"] for f in json.loads((out / "scorecard.json").read_text())["findings"]}


def test_the_findings_that_hold_in_every_member_of_the_ensemble_hold_on_the_default(reproduced):
    """The verdicts `fingerexo reproduce --ensemble models/ensemble_plausible.csv` gives in all eight members
    (README, "Every finding over an ensemble of plausible fits") hold on the default model, its central
    member, on this 16-case study too: tracking, the reactions' smoothness and DIP < PIP < MCP order, k1
    and k2 in the load path, the exotendons carrying most of the force with the muscles' force flat over
    stiffness, imbalance, contracture and recovery; two healthy targets calibrated, the muscle force not
    met (the trade-off). Findings undetermined over the ensemble (tracking vs stiffness, k3 vs k4 on the
    finger error) are not asserted either way: on one fit they are knife-edge."""
    out, _ = reproduced
    verdicts = _verdicts(out)
    for key in ("healthy_tracking", "reaction_smoother", "reaction_order", "k1_k2_load_path",
                "exotendons_carry_most", "muscle_force_flat", "imbalance", "contracture", "recovery"):
        assert verdicts[key] == "holds", key
    for key in ("healthy_mean_exotendon_force_N", "healthy_mean_muscle_excitation"):
        assert verdicts[key] == "calibrated", key
    assert verdicts["healthy_mean_muscle_force_N"] == "not met"


@pytest.mark.xfail(strict=True, reason="k3 and k4 both act between the grounded base and the proximal link, "
                   "which is strapped to the proximal phalanx; k4's socket lies farther from the hinge (13 mm along "
                   "the link against k3's 5 mm post), so per N/m it loads MCP more")
def test_joint_reaction_follows_k3_more_than_k4(reproduced):
    assert _verdicts(reproduced[0])["reaction_k3_over_k4"] == "holds"


@pytest.mark.xfail(strict=True, reason="the joint reactions are set by the cables' co-contraction (TE against "
                   "TFP and TFD) over the passive flexors of the extended wrist; the dorsal springs, stretched by "
                   "flexion, pull towards extension as TE does, so a stiffer spring takes over part of TE's "
                   "tension instead of adding to the load (departs in 8 of 8 members)")
def test_joint_reactions_rise_with_stiffness(reproduced):
    verdicts = _verdicts(reproduced[0])
    assert verdicts["reaction_rises"] == "holds" or verdicts["reaction_rises_grid"] == "holds"


@pytest.mark.xfail(strict=True, reason="FDSI works passively on the default patient (the extended wrist stretches "
                   "it: mean excitation 0.0004 for 7.1 N): halving its F0 halves a passive flexion force, so the "
                   "extension the device's TE supplies against it falls too (exotendons -47 %), and the 0.05 "
                   "excitation cap never binds (departs in 8 of 8 members)")
def test_a_weak_fdsi_needs_more_exotendon_force(reproduced):
    verdicts = _verdicts(reproduced[0])
    assert verdicts["weak_fdsi"] == "holds" or verdicts["weak_fdsi_excitation"] == "holds"


@pytest.mark.xfail(strict=True, reason="the joint springs rest near extension (MCP 12.9, PIP/DIP 1.6 deg): doubled, "
                   "they pull the finger towards extension, which on the default patient its active muscles, the "
                   "extensors, supply (the device flexes it), so they need 5-7 % less excitation (8 of 8 members)")
def test_hypertonicity_needs_more_excitation(reproduced):
    assert _verdicts(reproduced[0])["hypertonicity"] == "holds"


def test_the_experiments_bounds_bind_or_are_reported_as_no_ops(reproduced):
    """The flexors' 0.8 floor (imbalance) and the 15 % recovery bound bind for part of the trial. The paper's
    u_FDSI <= 0.05 cannot on the default patient: its healthy FDSI never reaches that excitation (it works
    passively), and the experiment says so (`no_op`). The 85 % recovery bound does not bind either (the
    healthy finger-muscle excitations stay below 0.85): that variant is the healthy finger, and the
    experiment compares 15 % against it."""
    out, _ = reproduced
    for name, variant in (("imbalance", "imbalance"), ("recovery", "recovery_15")):
        comparison = pd.read_parquet(out / "experiments" / name / "comparison.parquet").set_index("variant")
        assert comparison.loc[variant, "bound_active_frac"] > 0 and not comparison.loc[variant, "no_op"], name
    comparison = pd.read_parquet(out / "experiments" / "weak_fdsi_excitation" / "comparison.parquet").set_index("variant")
    assert comparison.loc["weak_fdsi_excitation", "bound_active_frac"] == 0.0
    assert comparison.loc["weak_fdsi_excitation", "no_op"]


def test_a_study_that_does_not_sweep_every_spring_is_refused_before_any_work(tmp_path):
    study = tmp_path / "k1_only.yaml"
    study.write_text(yaml.safe_dump({"trial": str(CONFIGS / "healthy.yaml"), "series": "none",
                                     "sweep": {"design": "grid", "parameters": {"k1": [250, 750]}}}))
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["reproduce", "--study", str(study), "--out", str(out)])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert str(study) in result.output and "k2, k3, k4 not swept" in result.output
    assert not out.exists()
