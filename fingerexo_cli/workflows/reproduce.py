"""``fingerexo reproduce``: the paper's case study (Agarwal et al. 2016, §4.2-4.3) rerun on this model and
scored finding by finding.

It runs the healthy trial (``configs/healthy.yaml``), the paper's low and high stiffness designs (Figs 10,
12, 13: ``configs/low_stiffness.yaml``, ``configs/high_stiffness.yaml``), the six virtual experiments
(``configs/experiments/*.yaml``) and a stiffness study: by default the slice ``configs/stiffness_slice.yaml``
(k1, k2 at the ends of their range, k3 and k4 over theirs), with ``full`` the paper's whole 2592-case grid
(``configs/stiffness.yaml``). ``model`` runs every one of them on another model file (an alternative
topology). Each finding is one row: the paper's value or direction, ours, and ``holds`` / ``departs``
(``calibrated`` for the healthy-trial numbers the unpublished values were fitted to: not predictions).

How a finding over the grid is measured (feasible designs only, ``status == ok``):
* slopes: least squares of the metric on (1, k1, k2, k3, k4), per 1000 N/m;
* "grows with stiffness": the share of feasible designs in the upper half of k1 + k2 + k3 + k4 against
  the lower half;
* "smoother": the coefficient of variation (std / mean) of the metric over the grid.
"""

from __future__ import annotations

import json
import os
import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd
import yaml

from fingerexo_cli.errors import SpecError
from fingerexo_cli.workflows.ensemble import member_models, read_table
from fingerexo_cli.workflows.experiments import ExperimentResult, list_experiments, run_experiment
from fingerexo_cli.batch.single import run_trial_to_folder
from fingerexo_cli.batch.study import run_study
from fingerexo_cli.batch.plan import load_study, load_trial
from fingerexo_cli.io.store import committed_folder, final_path, write_csv, write_manifest, write_text
from fingerexo_cli.names import FINGER_JOINTS, SPRINGS
from fingerexo_cli.paths import CONFIGS_DIR

CONFIGS = CONFIGS_DIR
SLICE_STUDY = CONFIGS / "stiffness_slice.yaml"
FULL_STUDY = CONFIGS / "stiffness.yaml"
# The paper's healthy-trial numbers (§4.3.1-4.3.2, Eq. 7/8 averages) and tracking (§4.3.3).
PAPER_HEALTHY = {"mean_muscle_force_N": 8.28, "mean_exotendon_force_N": 19.04, "mean_muscle_excitation": 0.05}
PAPER_HEALTHY_RMS_DEG = {"mcp": 2.20, "pip": 1.24, "dip": 0.55}
PAPER_IMBALANCE_RMS_DEG = {"mcp": 4.82, "pip": 25.53, "dip": 60.26}
CALIBRATION_TOLERANCE = 0.25     # the healthy-trial numbers count as met within +-25 %
# Findings read from the paper's low and high stiffness designs (Figs 10, 12, 13): they need both trials
# to run to the end (a truncated trial's averages are not comparable).
MIN_EFFECT_PCT = 0.5             # a direction counts only where the change is at least this (% of the mean)
PAIR_FINDINGS = ("exo_oscillate_low", "tracking_improves_stiffness", "reaction_rises", "exotendon_force_rises",
                 "muscle_force_flat")


@dataclass
class Finding:
    key: str
    section: str
    finding: str
    paper: str
    ours: str
    verdict: str          # holds | departs | calibrated | not met
    note: str = ""


@dataclass
class ReproduceResult:
    out_dir: Path
    findings: list[Finding]
    wall_s: float
    model: str
    study: str
    files: list[Path] = field(default_factory=list)

    @property
    def counts(self) -> dict[str, int]:
        return count_verdicts(self.findings)


def count_verdicts(findings) -> dict[str, int]:
    """How many findings have each verdict, in order of first appearance."""
    out: dict[str, int] = {}
    for f in findings:
        out[f.verdict] = out.get(f.verdict, 0) + 1
    return out


def _pct(new: float, old: float) -> float:
    return 100.0 * (new - old) / old if old else float("nan")


def _fmt(x: float, digits: int = 3) -> str:
    return "nan" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def grid_slopes(grid: pd.DataFrame, metric: str) -> dict[str, float]:
    """Least-squares slopes of ``metric`` on k1-k4 over the feasible designs, per 1000 N/m (nan where the
    grid does not vary a spring or has too few designs)."""
    ok = grid[(grid["status"] == "ok") & np.isfinite(grid.get(metric, pd.Series(dtype=float)))] \
        if metric in grid else grid.iloc[0:0]
    varied = [k for k in SPRINGS if k in ok and ok[k].nunique() > 1]
    if len(ok) < len(varied) + 2:
        return {k: float("nan") for k in SPRINGS}
    design = np.column_stack([np.ones(len(ok))] + [ok[k].to_numpy(float) / 1000.0 for k in varied])
    coef, *_ = np.linalg.lstsq(design, ok[metric].to_numpy(float), rcond=None)
    slopes = {k: float("nan") for k in SPRINGS}
    slopes.update({k: float(c) for k, c in zip(varied, coef[1:])})
    return slopes


def _range_change_pct(grid: pd.DataFrame, metric: str, spring: str) -> float:
    """Change of ``metric`` over ``spring``'s range on the grid (slope x range), % of its mean."""
    slope = grid_slopes(grid, metric)[spring]
    ok = grid[grid["status"] == "ok"]
    if not np.isfinite(slope) or spring not in ok or not len(ok):
        return float("nan")
    span = (ok[spring].max() - ok[spring].min()) / 1000.0
    return 100.0 * slope * span / float(ok[metric].mean())


def _all_springs_change_pct(grid: pd.DataFrame, metric: str) -> float:
    """Change of ``metric`` with every spring moved from its lowest to its highest grid value together
    (the sum of the four slopes times each range), % of the metric's mean over the feasible designs."""
    changes = [_range_change_pct(grid, metric, k) for k in SPRINGS]
    changes = [c for c in changes if np.isfinite(c)]
    return float(np.sum(changes)) if changes else float("nan")


def _cv(grid: pd.DataFrame, metric: str) -> float:
    ok = grid[grid["status"] == "ok"]
    if metric not in ok or len(ok) < 2:
        return float("nan")
    values = ok[metric].to_numpy(float)
    return float(np.std(values) / abs(np.mean(values)))


def _holds(flag: bool) -> str:
    return "holds" if flag else "departs"


def score(healthy: dict, low: dict, high: dict, experiments: dict[str, ExperimentResult],
          grid: pd.DataFrame) -> list[Finding]:
    """Every finding of the paper's §4.2-4.3 this run can measure, in the paper's order."""
    rows: list[Finding] = []
    pair_ok = low.get("status") == "ok" and high.get("status") == "ok"
    pair_note = "" if pair_ok else "; ".join(
        f"{name} design {m.get('status')}: {m.get('reason')}" for name, m in (("low", low), ("high", high))
        if m.get("status") != "ok")

    has_exo = "exo_angle_metric_deg" in healthy and np.isfinite(healthy.get("exo_angle_metric_deg", np.nan))
    findings = (healthy_findings(healthy) + tracking_findings(low, high, grid, has_exo)
                + reaction_findings(healthy, low, high, grid, has_exo) + force_findings(healthy, low, high, grid)
                + experiment_findings(healthy, experiments))
    for finding in findings:
        if finding.key in PAIR_FINDINGS and not pair_ok:      # a finding on the two designs needs both
            finding.verdict = "departs"
            finding.note = (finding.note + "; " if finding.note else "") + pair_note
        rows.append(finding)
    return rows


def healthy_findings(healthy: dict) -> list[Finding]:
    """The healthy trial: what the calibration fitted (not predictions), and its tracking (§4.3.1-4.3.2)."""
    rows: list[Finding] = []
    add = rows.append
    for metric, target in PAPER_HEALTHY.items():
        value = float(healthy.get(metric, np.nan))
        within = abs(value / target - 1.0) <= CALIBRATION_TOLERANCE
        add(Finding(f"healthy_{metric}", "4.3.1-4.3.2", f"healthy trial: {metric} (calibration target)",
                    f"{target:g}", _fmt(value), "calibrated" if within else "not met",
                    f"{_pct(value, target):+.1f} % of the paper's; the calibration's tolerance is +-25 %"))
    rms = {j: float(healthy.get(f"rms_deg_{j}", np.nan)) for j in PAPER_HEALTHY_RMS_DEG}
    add(Finding("healthy_tracking", "4.2.1, Fig 10", "the finger joints track the reference closely",
                " / ".join(f"{v:g}" for v in PAPER_HEALTHY_RMS_DEG.values()) + " deg RMS (MCP/PIP/DIP)",
                " / ".join(_fmt(v) for v in rms.values()) + " deg",
                _holds(all(v <= 2.5 for v in rms.values())), "each joint within 2.5 deg"))
    return rows


def tracking_findings(low: dict, high: dict, grid: pd.DataFrame, has_exo: bool) -> list[Finding]:
    """§4.2.1: tracking and feasibility over the stiffness grid and Fig 10's two designs."""
    rows: list[Finding] = []
    add = rows.append
    ok = grid["status"] == "ok"
    n, n_ok = len(grid), int(ok.sum())
    total = grid[list(SPRINGS)].sum(axis=1)
    upper = total > total.median()
    share_low, share_high = float(ok[~upper].mean()), float(ok[upper].mean())
    add(Finding("feasible_region_grows", "4.2.1, Figs 8-9", "the feasible region grows with stiffness",
                "infeasible designs at low stiffness",
                f"{n_ok}/{n} feasible; {100 * share_low:.0f} % in the softer half, {100 * share_high:.0f} % in the stiffer",
                _holds(share_high > share_low), "share of feasible designs by k1+k2+k3+k4 below/above the median"))
    ordered = (grid["k1"] <= grid["k2"]) & (grid["k2"] <= grid["k3"]) & (grid["k3"] <= grid["k4"])
    infeasible = ~ok
    if infeasible.any():
        violate = float((~ordered[infeasible]).mean())
        ok_ordered = float(ok[ordered].mean()) if ordered.any() else float("nan")
        ok_unordered = float(ok[~ordered].mean()) if (~ordered).any() else float("nan")
        ours = (f"{100 * violate:.0f} % of the {int(infeasible.sum())} infeasible designs violate it; feasible "
                f"{100 * ok_ordered:.0f} % of ordered, {100 * ok_unordered:.0f} % of unordered designs")
        holds = violate > 0.5 and ok_ordered > ok_unordered
    else:
        ours, holds = "no infeasible design", False
    add(Finding("infeasible_violate_order", "4.2.1", "infeasible designs violate k1 <= k2 <= k3 <= k4",
                "feasible regions satisfy k1 <= k2 <= k3 <= k4", ours, _holds(holds)))
    if has_exo and "exo_angle_metric_deg" in grid:
        g = grid[ok]
        lo3, hi3 = g["k3"].quantile(1 / 3), g["k3"].quantile(2 / 3)
        lo4, hi4 = g["k4"].quantile(1 / 3), g["k4"].quantile(2 / 3)
        soft = g[(g["k3"] <= lo3) & (g["k4"] <= lo4)]["exo_angle_metric_deg"].mean()
        stiff = g[(g["k3"] >= hi3) & (g["k4"] >= hi4)]["exo_angle_metric_deg"].mean()
        add(Finding("exo_metric_k3_k4", "4.2.1, Fig 8", "exo angle metric improves as k3 and k4 rise together",
                    "lower at high k3 and k4", f"{_fmt(soft)} deg (both low) -> {_fmt(stiff)} deg (both high)",
                    _holds(_pct(stiff, soft) <= -MIN_EFFECT_PCT), "mean over the lower and upper thirds of k3 and k4"))
        osc_low, osc_high = float(low.get("exo_angle_metric_deg", np.nan)), float(high.get("exo_angle_metric_deg", np.nan))
        add(Finding("exo_oscillate_low", "4.2.1, Fig 10", "exo links oscillate more at low stiffness",
                    "larger exo link excursions at low stiffness", f"exo angle metric {_fmt(osc_low)} deg (low) vs "
                    f"{_fmt(osc_high)} deg (high)", _holds(_pct(osc_high, osc_low) <= -MIN_EFFECT_PCT), "Fig 10's two designs"))
    else:
        for key, section, text in (("exo_metric_k3_k4", "4.2.1, Fig 8", "exo angle metric improves as k3 and k4 rise together"),
                                   ("exo_oscillate_low", "4.2.1, Fig 10", "exo links oscillate more at low stiffness")):
            add(Finding(key, section, text, "lower at high stiffness", "not defined: the exo links have no "
                        "rotation of their own in this model (fixed to the straps)", "departs"))
    slopes_err = grid_slopes(grid, "finger_angle_error_deg")
    add(Finding("finger_error_k3_over_k4", "4.2.1, Fig 9", "finger angle error improves more with k3 than with k4",
                "d/dk3 < d/dk4 < 0", f"slopes k3 {_fmt(slopes_err['k3'])}, k4 {_fmt(slopes_err['k4'])} deg per 1000 N/m",
                _holds(slopes_err["k3"] < 0 and slopes_err["k3"] < slopes_err["k4"]
                       and _range_change_pct(grid, "finger_angle_error_deg", "k3") <= -MIN_EFFECT_PCT)))
    err_low, err_high = float(low.get("finger_angle_error_deg", np.nan)), float(high.get("finger_angle_error_deg", np.nan))
    add(Finding("tracking_improves_stiffness", "4.2.1, Fig 10", "increasing stiffness improves tracking",
                "better tracking at high stiffness", f"{_fmt(err_low)} deg (low) -> {_fmt(err_high)} deg (high)",
                _holds(_pct(err_high, err_low) <= -MIN_EFFECT_PCT), "finger angle error metric (Eq. 4), Fig 10's two designs"))
    return rows


def reaction_findings(healthy: dict, low: dict, high: dict, grid: pd.DataFrame, has_exo: bool) -> list[Finding]:
    """§4.2.2 (and §5.1): joint reactions over the grid, the two designs and the healthy trial."""
    rows: list[Finding] = []
    add = rows.append
    cv_jr, cv_err = _cv(grid, "joint_reaction_N"), _cv(grid, "finger_angle_error_deg")
    cv_exo = _cv(grid, "exo_angle_metric_deg") if has_exo else float("nan")
    smoother = cv_jr < cv_err and (not np.isfinite(cv_exo) or cv_jr < cv_exo)
    add(Finding("reaction_smoother", "4.2.2, Fig 11", "joint reaction metric varies less than the kinematic metrics",
                "dynamics less sensitive to stiffness than kinematics",
                f"CV: reaction {_fmt(cv_jr)}, finger error {_fmt(cv_err)}, exo angle {_fmt(cv_exo)}", _holds(smoother),
                "coefficient of variation over the feasible grid"))
    slopes_jr = grid_slopes(grid, "joint_reaction_N")
    add(Finding("reaction_k3_over_k4", "4.2.2, Fig 11", "joint reaction follows k3 more than k4",
                "|d/dk3| > |d/dk4| (k4 grounded by the base)",
                f"slopes k3 {_fmt(slopes_jr['k3'])}, k4 {_fmt(slopes_jr['k4'])} N per 1000 N/m",
                _holds(abs(slopes_jr["k3"]) > abs(slopes_jr["k4"])
                       and abs(_range_change_pct(grid, "joint_reaction_N", "k3")) >= MIN_EFFECT_PCT)))
    jr_low, jr_high = float(low.get("joint_reaction_N", np.nan)), float(high.get("joint_reaction_N", np.nan))
    add(Finding("reaction_rises", "4.2.2, Fig 12", "joint reactions rise with stiffness",
                "higher at high stiffness", f"{_fmt(jr_low, 4)} N (low) -> {_fmt(jr_high, 4)} N (high)",
                _holds(_pct(jr_high, jr_low) >= MIN_EFFECT_PCT), "joint reaction metric (Eq. 6), Fig 12's two designs"))
    rise = _all_springs_change_pct(grid, "joint_reaction_N")
    add(Finding("reaction_rises_grid", "4.2.2, Fig 11", "joint reactions rise with stiffness (over the grid)",
                "higher at high stiffness", f"{rise:+.2f} % with all four springs from their lowest to their highest",
                _holds(rise >= MIN_EFFECT_PCT), "sum of the four slopes x each range, % of the mean"))
    r = {j: float(healthy.get(f"rms_reaction_N_{j}", np.nan)) for j in FINGER_JOINTS}
    add(Finding("reaction_order", "5.1", "joint reactions grow from DIP to PIP to MCP (as Chao et al.)",
                "DIP < PIP < MCP", " / ".join(f"{_fmt(v)}" for v in (r["dip"], r["pip"], r["mcp"])) + " N (DIP/PIP/MCP)",
                _holds(r["dip"] < r["pip"] < r["mcp"]), "RMS resultant per joint, healthy trial"))
    springs_matter = []
    for spring in ("k1", "k2"):
        changes = [abs(_range_change_pct(grid, m, spring)) for m in ("joint_reaction_N", "mean_exotendon_force_N")]
        springs_matter.append(max(c for c in changes if np.isfinite(c)) if any(np.isfinite(changes)) else float("nan"))
    add(Finding("k1_k2_load_path", "4.2, Figs 8-11", "k1 and k2 shape the metrics (springs in the load path)",
                "panels differ with k1 and k2",
                f"largest change of joint reaction or exotendon force over the range: k1 {_fmt(springs_matter[0])} %, "
                f"k2 {_fmt(springs_matter[1])} %", _holds(all(np.isfinite(springs_matter)) and min(springs_matter) >= 2.0),
                ">= 2 % each"))
    return rows


def force_findings(healthy: dict, low: dict, high: dict, grid: pd.DataFrame) -> list[Finding]:
    """§4.2.3: muscle and exotendon forces."""
    rows: list[Finding] = []
    add = rows.append
    mus, exo = float(healthy.get("mean_muscle_force_N", np.nan)), float(healthy.get("mean_exotendon_force_N", np.nan))
    add(Finding("exotendons_carry_most", "4.2.3, Fig 13", "the exotendons apply most of the force",
                "19.04 N (exotendons) vs 8.28 N (muscles)", f"{_fmt(exo)} N vs {_fmt(mus)} N", _holds(exo > mus)))
    exo_low, exo_high = float(low.get("mean_exotendon_force_N", np.nan)), float(high.get("mean_exotendon_force_N", np.nan))
    d_exo_pair = _pct(exo_high, exo_low)
    add(Finding("exotendon_force_rises", "4.2.3, Fig 13", "exotendon force rises with stiffness",
                "higher at high stiffness", f"{_fmt(exo_low, 4)} N -> {_fmt(exo_high, 4)} N ({_pct(exo_high, exo_low):+.1f} %)",
                _holds(d_exo_pair >= MIN_EFFECT_PCT), "Fig 13's two designs"))
    rise = _all_springs_change_pct(grid, "mean_exotendon_force_N")
    slopes_exo = grid_slopes(grid, "mean_exotendon_force_N")
    add(Finding("exotendon_force_rises_grid", "4.2.3", "exotendon force rises with stiffness (over the grid)",
                "higher at high stiffness", f"{rise:+.2f} % with all four springs from lowest to highest (slopes "
                + ", ".join(f"{k} {_fmt(slopes_exo[k])}" for k in SPRINGS) + " N per 1000 N/m)",
                _holds(rise >= MIN_EFFECT_PCT), "sum of the four slopes x each range, % of the mean"))
    mus_low, mus_high = float(low.get("mean_muscle_force_N", np.nan)), float(high.get("mean_muscle_force_N", np.nan))
    d_mus, d_exo = _pct(mus_high, mus_low), _pct(exo_high, exo_low)
    add(Finding("muscle_force_flat", "4.2.3", "stiffer springs do not raise the muscles' force",
                "muscle force requirement unchanged", f"{_fmt(mus_low, 4)} N -> {_fmt(mus_high, 4)} N ({d_mus:+.1f} %)",
                _holds(d_mus <= max(2.0, 0.5 * d_exo)), "rise <= 2 % or <= half the exotendons' relative rise"))
    return rows


STOP_SHARE_NOTED = 0.05    # a variant whose range stops carry more of a joint's torque is noted as such


def experiment_findings(healthy: dict, experiments: dict[str, ExperimentResult]) -> list[Finding]:
    """§4.3: the virtual experiments against the healthy trial."""
    rows: list[Finding] = []
    add = rows.append
    def comparison(name: str, variant: str | None = None) -> dict | None:
        result = experiments.get(name)
        if result is None:
            return None
        rows = {c["variant"]: c for c in result.comparison}
        return rows[variant] if variant else next(iter(rows.values()))

    def exp_row(key, section, text, paper, name, ours_fn, holds_fn, note_fn=None):
        c = comparison(name)
        if c is None:
            add(Finding(key, section, text, paper, "not run", "departs"))
            return
        note = note_fn(c) if note_fn else ""
        share = c.get("limit_torque_share", float("nan"))
        if np.isfinite(share) and share > STOP_SHARE_NOTED:
            note = (note + "; " if note else "") + (f"the range stops carry {100 * share:.0f} % of a joint's "
                                                    f"torque ({c.get('max_past_range_deg', float('nan')):.1f} deg "
                                                    f"past the range at most)")
        for flag, words in ((c.get("status") != "ok", f"variant status {c.get('status')}"),
                            (c.get("unchanged", False), "identical to the healthy trial: the edit changes nothing here")):
            note = ((note + "; " if note else "") + words) if flag else note
        add(Finding(key, section, text, paper, ours_fn(c), _holds(holds_fn(c)), note))

    def force_changes(c):
        return (f"muscles {c['eq7_muscle_force_change_pct']:+.2f} %, exotendons {c['eq7_exotendon_force_change_pct']:+.2f} %")

    def bound_note(c):
        frac = c.get("bound_active_frac", float("nan"))
        return "" if not np.isfinite(frac) else f"bound active {100 * frac:.0f} % of the trial"

    exp_row("weak_fdsi", "4.3.1", "weak FDSI (F0 x 0.5): less muscle force, more exotendon force",
            "muscles -25.38 %, exotendons +4.12 %", "weak_fdsi", force_changes,
            lambda c: c["eq7_muscle_force_change_N"] < 0 < c["eq7_exotendon_force_change_N"])
    exp_row("weak_fdsi_excitation", "4.3.1", "weak FDSI (u <= 0.05): less muscle force, more exotendon force",
            "muscles -13.76 %, exotendons +2.47 %", "weak_fdsi_excitation", force_changes,
            lambda c: c["eq7_muscle_force_change_N"] < 0 < c["eq7_exotendon_force_change_N"] and not c["no_op"],
            bound_note)
    a, b = comparison("weak_fdsi"), comparison("weak_fdsi_excitation")
    if a is not None and b is not None:
        add(Finding("weakness_degree", "3.5.1, 4.3.1", "the larger muscle-force loss needs the larger exotendon increase",
                    "dystrophy -25.38/+4.12 % vs excitation cap -13.76/+2.47 %",
                    f"dystrophy {a['eq7_muscle_force_change_pct']:+.2f}/{a['eq7_exotendon_force_change_pct']:+.2f} %, "
                    f"cap {b['eq7_muscle_force_change_pct']:+.2f}/{b['eq7_exotendon_force_change_pct']:+.2f} %",
                    _holds((a["eq7_muscle_force_change_N"] < b["eq7_muscle_force_change_N"])
                           == (a["eq7_exotendon_force_change_N"] > b["eq7_exotendon_force_change_N"])
                           and a["eq7_exotendon_force_change_N"] > 0 and b["eq7_exotendon_force_change_N"] > 0)))
    exp_row("hypertonicity", "4.3.2", "hypertonicity (2x joint stiffness): more excitation and muscle force",
            "excitation +99.99 %, muscle force +32.93 %", "hypertonicity",
            lambda c: (f"excitation {100 * c['eq8_muscle_excitation_change'] / max(healthy.get('mean_muscle_excitation', np.nan), 1e-12):+.2f} %, "
                       f"muscle force {c['eq7_muscle_force_change_pct']:+.2f} %"),
            lambda c: c["eq8_muscle_excitation_change"] > 0 and c["eq7_muscle_force_change_N"] > 0)
    exp_row("imbalance", "4.3.3", "imbalanced muscles (flexors u >= 0.8): larger joint RMS error",
            " / ".join(f"{v:g}" for v in PAPER_IMBALANCE_RMS_DEG.values()) + " vs "
            + " / ".join(f"{v:g}" for v in PAPER_HEALTHY_RMS_DEG.values()) + " deg", "imbalance",
            lambda c: " / ".join(_fmt(c[f"eq9_rms_deg_{j}"]) for j in FINGER_JOINTS) + " vs "
            + " / ".join(_fmt(c[f"eq9_rms_deg_{j}_healthy"]) for j in FINGER_JOINTS) + " deg",
            lambda c: all(c[f"eq9_rms_deg_{j}"] > c[f"eq9_rms_deg_{j}_healthy"] for j in FINGER_JOINTS),
            bound_note)
    exp_row("contracture", "4.3.4", "FDSI contracture (l_opt x 0.9): more muscle force, FDSI most at start and end",
            "muscle force +10.05 %", "contracture",
            lambda c: f"muscle force {c['eq7_muscle_force_change_pct']:+.2f} %, FDSI ends - middle "
                      f"{_fmt(c.get('fdsi_ends_minus_middle_N', np.nan))} N",
            lambda c: c["eq7_muscle_force_change_N"] > 0 and c.get("fdsi_ends_minus_middle_N", -1) > 0)
    r15, r85 = comparison("recovery", "recovery_15"), comparison("recovery", "recovery_85")
    if r15 is not None and r85 is not None:
        fdsi85 = r85.get("delta_active_force_N_FDSI", np.nan)
        b15, b85 = r15.get("bound_active_frac", np.nan), r85.get("bound_active_frac", np.nan)
        add(Finding("recovery", "4.3.5, Fig 19", "more active muscle force at 85 % than at 15 % recovery",
                    "more active force with recovery",
                    f"{_fmt(r15['active_muscle_force_N'])} N (15 %) -> {_fmt(r85['active_muscle_force_N'])} N (85 %)",
                    _holds(r85["active_muscle_force_N"] > r15["active_muscle_force_N"] and not r15["no_op"]),
                    f"bounds active {100 * b15:.0f} % (15 %) and {100 * b85:.0f} % (85 %) of the trial; FDSI "
                    f"active force change at 85 % {_fmt(fdsi85)} N"))
    return rows


def write_scorecard(out: Path, findings: list[Finding], extra: dict[str, Any]) -> list[Path]:
    fields = list(asdict(findings[0]).keys()) if findings else ["key"]
    csv_path = write_csv(out / "scorecard.csv", pd.DataFrame([asdict(f) for f in findings], columns=fields),
                         index=False)
    json_path = write_text(out / "scorecard.json", json.dumps({**extra, "findings": [asdict(f) for f in findings]},
                                                              indent=2, default=str))
    return [csv_path, json_path]


def _study_file(out: Path, base: Path, model: Path | None) -> Path:
    """The stiffness study to run: the shipped file, or a copy pointing at another model (kept in ``out``)."""
    if model is None:
        return base
    data = yaml.safe_load(base.read_text())
    data["trial"] = str((base.parent / data["trial"]).resolve())
    # relative to the study file (how a study's overrides resolve): true in the staging folder it is
    # written in and in the folder that folder becomes (io.store.committed_folder), one level alike
    relative = os.path.relpath(Path(model).resolve(), out.resolve())
    data["overrides"] = list(data.get("overrides", [])) + [f"model={relative}"]
    return write_text(out / base.name, yaml.safe_dump(data, sort_keys=False))


def _check_stiffness_study(path: Path) -> None:
    """The scorecard reads slopes over k1-k4: the study must be valid and sweep each of them over at least
    two values (checked before any work)."""
    plan = load_study(path)
    flat = [k for k in SPRINGS if len({case.params.get(k) for case in plan.cases} - {None}) < 2]
    if flat:
        raise SpecError(f"{path}: field 'sweep': the stiffness study must sweep each of {', '.join(SPRINGS)} over "
                        f"at least two values; {', '.join(flat)} not swept")


def reproduce(out_dir: Path | str, full: bool = False, model: Path | str | None = None, workers: int | None = None,
              executor: str = "process", progress: bool = True, study: Path | str | None = None,
              log: Callable[[str], None] | None = None) -> ReproduceResult:
    """Rerun the paper's case study and score it finding by finding (``fingerexo reproduce``).

    The healthy trial, the low and high stiffness designs (Figs 10, 12, 13), the six virtual experiments
    and a stiffness study (the 144-design slice, or the 2592-case grid with ``full``), then each finding:
    the paper's value or direction, ours, ``holds`` / ``departs`` (``calibrated`` for the three healthy
    numbers the unpublished values were fitted to). Writes ``out_dir/scorecard.csv``,
    ``out_dir/scorecard.json`` and the runs in subfolders.

    Parameters
    ----------
    out_dir : Path or str
        Output folder.
    full : bool, default False
        The whole 2592-case grid instead of the slice.
    model : Path or str, optional
        Run everything on this model (default: ``models/finger_exo.xml``).
    workers : int, optional
        Parallel cases (default: ``os.cpu_count()``).
    executor : {"process", "serial", "dask"}, default ``"process"``
        Where the stiffness study's cases run.
    progress : bool, default True
        Show Rich progress bars.
    study : Path or str, optional
        Another stiffness study YAML (any study sweeping k1-k4 over the healthy trial).
    log : callable, optional
        Receives one-line messages.

    Returns
    -------
    ReproduceResult
        ``findings`` (each: section, finding, paper, ours, verdict, the measured value), ``wall_s`` (s),
        the ``model`` and ``study`` used, and the files written.

    Raises
    ------
    SpecError
        A ``study`` that does not sweep k1-k4.
    ModelError
        A ``model`` that lacks the finger's joints or the device.
    OutputError
        ``out_dir`` unusable or held by another run.

    Examples
    --------
    >>> from fingerexo_cli import reproduce
    >>> result = reproduce("results/reproduce", workers=2)          # under if __name__ == "__main__"
    >>> {f.verdict for f in result.findings} <= {"holds", "departs", "calibrated", "not met"}
    True
    """
    start = time.perf_counter()
    log = log or (lambda message: None)
    model_path = Path(model).resolve() if model is not None else None
    if model_path is not None and not model_path.is_file():
        raise SpecError(f"--model {model}: model file not found")
    if study is not None and full:
        raise SpecError("--study and --full: choose one stiffness study")
    base_study = Path(study) if study is not None else (FULL_STUDY if full else SLICE_STUDY)
    if not base_study.is_file():
        raise SpecError(f"--study {study}: file not found")
    _check_stiffness_study(base_study)
    overrides = [f"model={model_path}"] if model_path is not None else []
    with committed_folder(out_dir, "reproduce") as out:
        log("healthy, low and high stiffness trials")
        healthy = run_trial_to_folder(CONFIGS / "healthy.yaml", overrides, out / "healthy")
        low = run_trial_to_folder(CONFIGS / "low_stiffness.yaml", overrides, out / "low_stiffness")
        high = run_trial_to_folder(CONFIGS / "high_stiffness.yaml", overrides, out / "high_stiffness")
        experiments = {}
        for name in list_experiments():
            log(f"experiment {name}")
            experiments[name] = run_experiment(name, out / "experiments" / name, overrides=overrides)
        study = _study_file(out, base_study, model_path)
        log(f"stiffness study {study.name}")
        summary = run_study(study, out / "stiffness", workers=workers, executor=executor, progress=progress)
        if summary.interrupted:
            raise KeyboardInterrupt
        grid = pd.read_parquet(out / "stiffness" / "metrics.parquet")
        findings = score(healthy, low, high, experiments, grid)
        wall_s = time.perf_counter() - start
        model_name = str(final_path(model_path)) if model_path is not None else str(load_trial(CONFIGS / "healthy.yaml").model)
        extra = {"model": model_name, "study": study.name, "n_designs": len(grid), "wall_s": wall_s}
        files = write_scorecard(out, findings, extra)
        write_manifest(out / "manifest.json", {"full": full, "model": model_name}, extra)
    return ReproduceResult(final_path(out), findings, wall_s, model_name, study.name,
                           [final_path(f) for f in files + [out / "manifest.json"]])


# --- the ensemble scorecard ------------------------------------------------------------------------------

ENSEMBLE_VERDICTS = ("holds", "departs", "undetermined", "calibrated")
_NUMBER = re.compile(r"(?<![A-Za-z_\d.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")   # not a name's digit (k3)


@dataclass
class EnsembleFinding:
    key: str
    section: str
    finding: str
    paper: str
    verdict: str          # holds (in every member) | departs (in none) | undetermined | calibrated | not met
    holds_in: int
    ensemble_size: int
    ours_min: float       # the first number of each member's "ours", over the ensemble
    ours_max: float
    ours_central: str     # the central member's "ours"
    note: str = ""


@dataclass
class EnsembleResult:
    out_dir: Path
    findings: list[EnsembleFinding]
    members: list[ReproduceResult]
    wall_s: float

    @property
    def counts(self) -> dict[str, int]:
        return count_verdicts(self.findings)


def _first_number(text: str) -> float:
    match = _NUMBER.search(text or "")
    return float(match.group()) if match else float("nan")


def ensemble_findings(members: list[list[Finding]], central: int) -> list[EnsembleFinding]:
    """Each finding over the members' scorecards: in how many it holds, and the verdict across them."""
    n = len(members)
    by_key = [{f.key: f for f in findings} for findings in members]
    out = []
    for first in members[central]:
        rows = [m.get(first.key) for m in by_key]
        verdicts = [r.verdict if r is not None else "departs" for r in rows]
        holds_in = sum(v == "holds" for v in verdicts)
        if len(set(verdicts)) == 1 and verdicts[0] not in ("holds", "departs"):
            verdict = verdicts[0]              # a calibration target: calibrated (or not met) in every member
        elif set(verdicts) <= {"calibrated", "not met"}:
            verdict = "undetermined"
        else:
            verdict = "holds" if holds_in == n else "departs" if holds_in == 0 else "undetermined"
        numbers = [_first_number(r.ours) for r in rows if r is not None]
        finite = [x for x in numbers if np.isfinite(x)]
        notes = sorted({r.note for r in rows if r is not None and r.note})
        out.append(EnsembleFinding(first.key, first.section, first.finding, first.paper, verdict, holds_in, n,
                                   float(min(finite)) if finite else float("nan"),
                                   float(max(finite)) if finite else float("nan"), first.ours,
                                   "; ".join(notes[:2])))
    return out


def reproduce_ensemble(out_dir: Path | str, table: Path | str, full: bool = False, workers: int | None = None,
                       executor: str = "process", progress: bool = True, study: Path | str | None = None,
                       log: Callable[[str], None] | None = None) -> EnsembleResult:
    """The case study on every member of an ensemble table (``fingerexo ensemble``): each member's model
    written from the table and scored (``member_NN/``), then every finding scored across them
    (``scorecard.csv`` / ``.json`` with ``holds_in`` and ``ensemble_size``)."""
    start = time.perf_counter()
    log = log or (lambda message: None)
    members_table = read_table(table)
    central = int(np.flatnonzero(members_table["central"].astype(bool))[0]) if members_table["central"].any() else 0
    with committed_folder(out_dir, "reproduce") as out:
        models = member_models(table, out / "models")
        results = []
        for k, model in enumerate(models):
            log(f"member {k + 1} of {len(models)} ({model.name})")
            results.append(reproduce(out / f"member_{k:02d}", full=full, model=model, workers=workers,
                                     executor=executor, progress=progress, study=study))
        findings = ensemble_findings([r.findings for r in results], central)
        wall_s = time.perf_counter() - start
        extra = {"ensemble": str(Path(table).resolve()), "ensemble_size": len(models), "central_member": central,
                 "study": results[0].study if results else "", "wall_s": wall_s}
        fields = list(EnsembleFinding.__dataclass_fields__)
        write_csv(out / "scorecard.csv", pd.DataFrame([asdict(f) for f in findings], columns=fields), index=False)
        write_text(out / "scorecard.json", json.dumps({**extra, "findings": [asdict(f) for f in findings]},
                                                      indent=2, default=str))
        write_manifest(out / "manifest.json", {"full": full, "ensemble": str(table)}, extra)
    return EnsembleResult(final_path(out), findings, results, wall_s)
