"""The [CAL] table: design values fitted to the paper's healthy trial by ``fingerexo calibrate``.

``fingerexo calibrate configs/calibrate_paper.yaml`` runs the design optimiser (:mod:`fingerexo_cli.workflows.optimise`)
over ``design.*`` trial fields (:class:`fingerexo_cli.model.anatomy.Design`) against the paper's healthy-trial
numbers; :func:`record` then writes the best feasible evaluation into ``calibration_paper.json`` (beside
:mod:`anatomy`) under the topology of the calibrated model, with the metrics it gave, the run's size and
wall time. ``fingerexo build-models`` regenerates every model file from the priors plus that table.

``fingerexo ensemble ENSEMBLE.yaml --apply`` records instead the ensemble's central member (the medoid of
the plausible fits, :mod:`fingerexo_cli.workflows.ensemble`) with :func:`record_member`: the default model
is then the most central of the fits that meet every constraint, not the single best one.
"""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import pandas as pd

from fingerexo_cli.errors import SpecError
from fingerexo_cli.model import anatomy
from fingerexo_cli.model.build import model_design

RECORDED_METRICS = ("mean_muscle_force_N", "mean_exotendon_force_N", "mean_muscle_excitation",
                    "mean_exotendon_excitation", "rms_deg_mcp", "rms_deg_pip", "rms_deg_dip", "reserve_ratio",
                    "finger_angle_error_deg", "exo_angle_metric_deg")
DESIGN_PREFIX = "design."


def _read_table(path: Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {"topologies": {}}


def _at_bound(value: float, low: float, high: float) -> bool:
    """Within 0.1 % of the range of either physical bound: the fit went as far as the bound lets it."""
    return min(value - low, high - value) <= 1e-3 * (high - low)


def record(run_dir: Path | str, topology: str, config: str, table_path: Path = anatomy.CALIBRATION_FILE) -> dict:
    """Write the best feasible evaluation of the optimiser's run in ``run_dir`` as ``topology``'s [CAL]
    values; returns that entry. Raises SpecError where the run has no feasible evaluation."""
    run_dir = Path(run_dir)
    rows = pd.read_parquet(run_dir / "metrics.parquet")
    manifest = json.loads((run_dir / "manifest.json").read_text())
    feasible = rows[rows["feasible"]]
    if feasible.empty:
        raise SpecError(f"{run_dir}: no feasible evaluation to record (every candidate broke a constraint)")
    best = feasible.loc[feasible["score"].idxmin()]
    values = {c[len(DESIGN_PREFIX):]: float(best[c]) for c in rows.columns if c.startswith(DESIGN_PREFIX)}
    entry = {
        "values": values,
        "objective": float(best["objective"]),
        "metrics": {m: float(best[m]) for m in RECORDED_METRICS if m in best and pd.notna(best[m])},
        "targets": manifest.get("spec", {}).get("objective", {}).get("targets", {}),
        "bounds": {name: list(anatomy.DESIGN_BOUNDS[name][:2]) for name in values},
        "at_bound": sorted(name for name, v in values.items() if _at_bound(v, *anatomy.DESIGN_BOUNDS[name][:2])),
        "config": config,
        "n_evaluations": int(len(rows)),
        "n_feasible": int(len(feasible)),
        "best_eval": int(best["eval"]),
        "wall_s": float(manifest.get("wall_s", float("nan"))),
        "seed": manifest.get("spec", {}).get("seed"),
    }
    _write_entry(table_path, topology, entry)
    return entry


def record_member(table: pd.DataFrame, topology: str, config: str, calibration: str,
                  targets: dict, table_path: Path = anatomy.CALIBRATION_FILE) -> dict:
    """Write the ensemble table's central member as ``topology``'s [CAL] values; returns that entry."""
    central = table[table["central"].astype(bool)]
    if central.empty:
        raise SpecError(f"{config}: the ensemble has no central member to record")
    row = central.iloc[0]
    values = {c[len(DESIGN_PREFIX):]: float(row[c]) for c in table.columns if c.startswith(DESIGN_PREFIX)}
    entry = {
        "values": values,
        "objective": float(row["objective"]),
        "metrics": {m: float(row[m]) for m in RECORDED_METRICS if m in row and pd.notna(row[m])},
        "targets": targets,
        "bounds": {name: list(anatomy.DESIGN_BOUNDS[name][:2]) for name in values},
        "at_bound": sorted(name for name, v in values.items() if _at_bound(v, *anatomy.DESIGN_BOUNDS[name][:2])),
        "config": calibration,
        "ensemble": config,
        "member": int(row["member"]),
        "ensemble_size": int(len(table)),
        "best_eval": int(row["eval"]),
        "selection": "the ensemble's central member (medoid in prior-SD units), not the single best fit",
    }
    _write_entry(table_path, topology, entry)
    return entry


def _write_entry(table_path: Path, topology: str, entry: dict) -> None:
    table = _read_table(table_path)
    table.setdefault("topologies", {})[topology] = entry
    table["source"] = ("[CAL] fingerexo calibrate CONFIG --apply (the best feasible evaluation) or fingerexo "
                       "ensemble CONFIG --apply (the central member of the plausible fits) against the paper's "
                       "healthy-trial numbers (Agarwal et al. 2016 §4.3.1-4.3.2)")
    tmp = table_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(table, indent=2, sort_keys=True) + "\n")
    tmp.replace(table_path)


def model_topology(model_path: Path | str) -> str:
    """The topology recorded in a generated model file (SpecError for a model build-models did not write)."""
    design = model_design(mujoco.MjSpec.from_file(str(model_path)))
    if design is None:
        raise SpecError(f"{model_path}: not written by `fingerexo build-models`: no design table to calibrate")
    return str(design["topology"])
