"""Virtual experiments (Agarwal et al. 2016 §3.5, §4.3): a healthy baseline and impaired variants,
compared by Eq. 7 (average force change), Eq. 8 (average excitation change) and Eq. 9 (joint RMS
error), with the paper's hypothesis (i)-(v) checked on the result.

An experiment file (``configs/experiments/NAME.yaml``)::

    description: weak muscle by dystrophy (FDSI at 50 %)
    hypothesis: i
    trial: ../healthy.yaml
    variants:
      weak_fdsi:
        pathology: [{name: weak_muscle_strength, muscle: FDSI, factor: 0.5}]
        set: {}                  # optional dotted-key overrides of the variant's trial

Eq. 7: mean over the M muscles (or exotendons) of the time-averaged force difference (impaired -
healthy); Eq. 8 the same for excitation; Eq. 9 the RMS tracking error per joint.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fingerexo_cli.errors import SpecError
from fingerexo_cli.config.experiment import BASELINE, HYPOTHESES, ExperimentSpec, load_experiment
from fingerexo_cli.config.pathology import apply_pathologies
from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.names import EXOTENDONS, FINGER_JOINTS, MUSCLES
from fingerexo_cli.paths import EXPERIMENTS_DIR
from fingerexo_cli.batch.plan import check_trial_against_model, read_trial_dict, trial_from_dict
from fingerexo_cli.config.base import apply_overrides
from fingerexo_cli.io.store import committed_folder, write_manifest, write_series, write_table
from fingerexo_cli.sim.trial import run_trial

@dataclass
class ExperimentResult:
    name: str
    rows: list[dict[str, Any]]              # healthy first, then the variants
    comparison: list[dict[str, Any]]        # one row per variant
    hypothesis: str
    holds: bool
    notes: list[str] = field(default_factory=list)


def list_experiments() -> list[str]:
    return sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.yaml"))


def experiment_path(name: str) -> Path:
    path = EXPERIMENTS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise SpecError(f"experiment '{name}': unknown (allowed: {', '.join(list_experiments())})")
    return path


def plan_experiment(path: Path, overrides: list[str] | None = None):
    """The experiment's spec, its trial mappings (with the actuators each variant bounds) and their
    validated specs, each checked against its model: every input error before the baseline runs."""
    spec = load_experiment(path)
    trials = _variant_trials(path, spec, overrides)
    validated = {}
    for name, (trial, _) in trials.items():
        source = f"{path}: variants.{name}" if name != BASELINE else f"{path}: trial"
        validated[name] = trial_from_dict(trial, source, path.parent)
        check_trial_against_model(validated[name], source)
    return spec, trials, validated


def _variant_trials(path: Path, spec: ExperimentSpec, overrides: list[str] | None = None
                    ) -> dict[str, tuple[dict, tuple[str, ...]]]:
    base = read_trial_dict((path.parent / spec.trial).resolve(), overrides)
    trials = {BASELINE: (base, ())}
    for name, variant in spec.variants.items():
        edited = apply_pathologies(base, variant.pathology, source=f"{path}: variants.{name}")
        trials[name] = (apply_overrides(edited.trial, [f"{k}={v}" for k, v in variant.set.items()], TrialSpec), edited.bounded)
    return trials


def compare(healthy: dict[str, Any], impaired: dict[str, Any], bounded: tuple[str, ...]) -> dict[str, Any]:
    """Eq. 7, 8, 9 of one variant against the healthy baseline, per actuator and averaged."""
    row: dict[str, Any] = {}
    muscles = [m for m in MUSCLES if f"mean_force_N_{m}" in impaired]
    exos = [e for e in EXOTENDONS if f"mean_force_N_{e}" in impaired]
    for name in muscles + exos:
        row[f"delta_force_N_{name}"] = impaired[f"mean_force_N_{name}"] - healthy[f"mean_force_N_{name}"]
        row[f"delta_active_force_N_{name}"] = (impaired[f"mean_active_force_N_{name}"]
                                               - healthy[f"mean_active_force_N_{name}"])
        row[f"delta_excitation_{name}"] = impaired[f"mean_excitation_{name}"] - healthy[f"mean_excitation_{name}"]
    row["eq7_muscle_force_change_N"] = float(np.mean([row[f"delta_force_N_{m}"] for m in muscles]))
    row["eq7_exotendon_force_change_N"] = float(np.mean([row[f"delta_force_N_{e}"] for e in exos]))
    row["eq7_muscle_force_change_pct"] = 100 * row["eq7_muscle_force_change_N"] / np.mean(
        [healthy[f"mean_force_N_{m}"] for m in muscles])
    row["eq7_exotendon_force_change_pct"] = 100 * row["eq7_exotendon_force_change_N"] / np.mean(
        [healthy[f"mean_force_N_{e}"] for e in exos])
    row["eq8_muscle_excitation_change"] = float(np.mean([row[f"delta_excitation_{m}"] for m in muscles]))
    row["active_muscle_force_N"] = float(sum(impaired[f"mean_active_force_N_{m}"] for m in muscles))
    for joint in FINGER_JOINTS:
        if f"rms_deg_{joint}" in impaired:
            row[f"eq9_rms_deg_{joint}"] = impaired[f"rms_deg_{joint}"]
            row[f"eq9_rms_deg_{joint}_healthy"] = healthy[f"rms_deg_{joint}"]
    row["eq9_rms_deg_mean"] = float(np.mean([impaired[f"rms_deg_{j}"] for j in FINGER_JOINTS]))
    if bounded:
        fractions = {b: impaired.get(f"bound_active_frac_{b}", float("nan")) for b in bounded}
        row["bound_active_frac"] = float(max(fractions.values()))
        row["no_op"] = bool(row["bound_active_frac"] == 0.0)
    else:
        row["bound_active_frac"] = float("nan")
        row["no_op"] = False
    # an edit of nothing (a stiffness scale on joints without stiffness: a host's): tracking and forces as healthy
    same = [k for k in healthy if k.startswith(("rms_deg_", "mean_force_N_", "mean_excitation_"))]
    row["unchanged"] = bool(same) and all(impaired.get(k) == healthy[k] for k in same)
    row["limit_torque_share"] = float(impaired.get("limit_torque_share", float("nan")))
    row["max_past_range_deg"] = float(impaired.get("max_past_range_deg", float("nan")))
    row["status"] = impaired["status"]
    return row


def _early_late_share(series: dict[str, np.ndarray], healthy_series: dict[str, np.ndarray], muscle_col: int) -> float:
    """Mean FDSI force increase in the first and last quarters minus that in the middle half."""
    n = min(len(series["force_N"]), len(healthy_series["force_N"]))
    diff = series["force_N"][:n, muscle_col] - healthy_series["force_N"][:n, muscle_col]
    q = n // 4
    ends = np.r_[diff[:q], diff[n - q:]]
    return float(ends.mean() - diff[q:n - q].mean())


def check_hypothesis(key: str, comparison: dict[str, dict[str, Any]], extra: dict[str, float]) -> bool:
    if key == "i":
        return all(c["eq7_muscle_force_change_N"] < 0 and c["eq7_exotendon_force_change_N"] > 0
                   for c in comparison.values())
    if key == "ii":
        c = next(iter(comparison.values()))
        return c["eq8_muscle_excitation_change"] > 0 and c["eq7_muscle_force_change_N"] > 0
    if key == "iii":
        c = next(iter(comparison.values()))
        return c["eq9_rms_deg_mean"] > np.mean([c[f"eq9_rms_deg_{j}_healthy"] for j in FINGER_JOINTS])
    if key == "iv":
        c = next(iter(comparison.values()))
        return c["delta_force_N_FDSI"] > 0 and extra.get("fdsi_ends_minus_middle_N", -1.0) > 0
    if key == "v":
        return comparison["recovery_85"]["active_muscle_force_N"] > comparison["recovery_15"]["active_muscle_force_N"]
    raise SpecError(f"unknown hypothesis {key!r}")


def run_experiment(name_or_path: str | Path, out: Path | None = None,
                   overrides: list[str] | None = None) -> ExperimentResult:
    """Run a virtual experiment of the paper (section 3.5): the healthy baseline and every variant.

    Writes ``out/metrics.parquet`` (one row per variant), ``out/comparison.parquet`` (Eqs. 7-9 against the
    baseline per variant) and ``out/series.h5`` where ``out`` is given.

    Parameters
    ----------
    name_or_path : str or Path
        An experiment name (``weak_fdsi``, ``weak_fdsi_excitation``, ``hypertonicity``, ``imbalance``,
        ``contracture``, ``recovery``: ``configs/experiments/NAME.yaml``) or an experiment YAML.
    out : Path, optional
        Output folder (nothing written without it).
    overrides : list of str, optional
        ``KEY=VALUE`` edits of the baseline trial first (e.g. ``model=...`` for another model).

    Returns
    -------
    ExperimentResult
        ``rows`` (healthy first, then the variants' metrics), ``comparison`` (Eq. 7 force changes in %,
        Eq. 8 excitation change, Eq. 9 RMS errors in deg, the share an excitation bound binds),
        ``hypothesis`` (the paper's) and ``holds`` (whether this model shows it), ``notes``.

    Raises
    ------
    SpecError
        Unknown experiment name (the allowed ones listed), bad YAML, an experiment without variants.
    ModelError
        The model lacks a muscle or joint a variant edits.

    Examples
    --------
    >>> from fingerexo_cli import run_experiment
    >>> result = run_experiment("weak_fdsi", overrides=["trajectory.duration_s=2"])
    >>> result.comparison[0]["eq7_muscle_force_change_pct"] < 0
    True
    """
    path = Path(name_or_path) if str(name_or_path).endswith(".yaml") else experiment_path(str(name_or_path))
    spec, trials, validated = plan_experiment(path, overrides)
    if out is None:
        return _run_variants(path, spec, trials, validated)
    with committed_folder(out, "experiment") as out:     # held for the run; committed whole at its end
        return _run_variants(path, spec, trials, validated, out)


def _run_variants(path: Path, spec, trials: dict, validated: dict, out: Path | None = None) -> ExperimentResult:
    results = {name: run_trial(trial, source=str(path)) for name, trial in validated.items()}
    rows = [{"variant": name, **r.metrics} for name, r in results.items()]
    healthy = results[BASELINE].metrics
    comparison = {name: compare(healthy, results[name].metrics, trials[name][1]) for name in spec.variants}
    extra: dict[str, float] = {}
    notes: list[str] = []
    if spec.hypothesis == "iv":
        names = results[BASELINE].attrs["force_N"]
        roles = results[BASELINE].roles
        fdsi = roles["muscles"].get("FDSI", "FDSI") if roles else "FDSI"      # on a host, its name there
        variant = next(iter(spec.variants))
        extra["fdsi_ends_minus_middle_N"] = _early_late_share(results[variant].series, results[BASELINE].series,
                                                              names.index(fdsi))
        comparison[variant]["fdsi_ends_minus_middle_N"] = extra["fdsi_ends_minus_middle_N"]
    for name, c in comparison.items():
        if c["no_op"]:
            notes.append(f"{name}: its excitation bounds were never active: a no-op against healthy")
        elif c["unchanged"]:
            notes.append(f"{name}: identical to healthy: its edit changes nothing on this model")
        if c["status"] != "ok":
            notes.append(f"{name}: status {c['status']}: {results[name].metrics['reason']}")
    holds = check_hypothesis(spec.hypothesis, comparison, extra)
    result = ExperimentResult(path.stem, rows, [{"variant": k, **v} for k, v in comparison.items()],
                              spec.hypothesis, holds, notes)
    if out is not None:
        write_table(out / "metrics.parquet", rows)
        write_table(out / "comparison.parquet", result.comparison)
        write_series(out / "series.h5", {name: (r.series, r.attrs) for name, r in results.items()})
        write_manifest(out / "manifest.json", spec.model_dump(mode="json"),
                       {"experiment": path.stem, "hypothesis": HYPOTHESES[spec.hypothesis], "holds": holds,
                        "notes": notes, "base_trial": trials[BASELINE][0]})
    return result
