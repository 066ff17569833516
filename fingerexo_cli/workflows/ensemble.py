"""An ensemble of calibrations (``fingerexo ensemble ENSEMBLE.yaml``): the near-optimal set of a calibration
run with priors, thinned for diversity, so that a finding is scored on every plausible fit, not on one.

An ensemble YAML::

    calibration: calibrate_plausible.yaml   # the calibration (an optimisation over design.* with priors)
    members: 8                              # how many fits
    margin: 3.0                             # near-optimal: objective <= best feasible + margin

Generation (deterministic for a given calibration file, whose seed fixes the run):

1. the calibration is run (or an earlier run of it is read, ``--from``);
2. the near-optimal set: its feasible evaluations (every target, tracking, reserve and plausibility
   constraint met) whose objective is within ``margin`` of the best. The objective is the targets' terms
   plus the priors' sum of ((x - mean)/sd)^2, so ``margin`` is in those squared-SD units;
3. thinned by farthest-point sampling (Gonzalez 1985) in the space of the values scaled by their prior
   SDs: the best first, then each time the candidate farthest from every member chosen so far;
4. the most central member (least mean scaled distance to the others, the medoid) is marked ``central``:
   the one a single default model would be;
5. ``set`` replaces design values in every member (the same fits with one assumption changed: a what-if
   whose members are no longer the calibration's optima; the table's metrics are then the calibration's,
   not the members').

Output: ``ensemble.csv`` (member, central, eval, every design value, objective, prior_term, score and the
metrics the calibration constrains) and ``manifest.json``. :func:`member_models` writes each member's
MJCF from the table (``anatomy.Design`` priors with the member's values, the calibration's topology).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from pydantic import Field

from fingerexo_cli.config.base import Strict, load_yaml_as, resolve_paths
from fingerexo_cli.errors import SpecError
from fingerexo_cli.io.store import claimed_folder, write_csv, write_manifest, write_text
from fingerexo_cli.model import anatomy
from fingerexo_cli.model.calibration import DESIGN_PREFIX, model_topology
from fingerexo_cli.model.generate import exo_model_text
from fingerexo_cli.workflows.optimise import load_optimization, run_optimization

TABLE_FILE = "ensemble.csv"


class EnsembleSpec(Strict):
    """An ensemble of fits from one calibration run."""

    description: str | None = Field(None, description="free text")
    calibration: str = Field(description="calibration YAML (relative to this file's folder)")
    members: int = Field(8, description="number of fits in the ensemble", ge=2, le=64)
    margin: float = Field(3.0, description="near-optimal: objective within this of the best feasible one", gt=0)
    set: dict[str, float] = Field(default_factory=dict,
                                  description="design.* values replaced in every member after the selection: the "
                                              "same fits with one assumption changed (a what-if, not a refit)")


@dataclass
class EnsemblePlan:
    path: Path
    spec: EnsembleSpec
    calibration: Path


def load_ensemble(path: Path | str) -> EnsemblePlan:
    path = Path(path)
    spec = load_yaml_as(EnsembleSpec, path)
    calibration = (path.parent / spec.calibration).resolve()
    if not calibration.is_file():
        raise SpecError(f"{path}: field 'calibration': {spec.calibration} not found")
    plan = load_optimization(calibration)
    if not plan.spec.objective.priors:
        raise SpecError(f"{path}: field 'calibration': {spec.calibration} has no objective.priors; an ensemble "
                        "is drawn from a calibration regularised by priors")
    if not all(name.startswith(DESIGN_PREFIX) for name in plan.spec.variables):
        raise SpecError(f"{path}: field 'calibration': every variable of {spec.calibration} must be a design.* value")
    for name, value in spec.set.items():
        field = name[len(DESIGN_PREFIX):]
        if not name.startswith(DESIGN_PREFIX) or field not in anatomy.DESIGN_BOUNDS:
            raise SpecError(f"{path}: field 'set.{name}': not a design value (allowed: "
                            f"{', '.join(DESIGN_PREFIX + n for n in anatomy.DESIGN_BOUNDS)})")
        low, high, why = anatomy.DESIGN_BOUNDS[field]
        if not low <= value <= high:
            raise SpecError(f"{path}: field 'set.{name}': {value:g} is outside [{low:g}, {high:g}] ({why})")
    return EnsemblePlan(path=path, spec=spec, calibration=calibration)


def select_members(rows: pd.DataFrame, scales: dict[str, float], members: int, margin: float) -> pd.DataFrame:
    """The near-optimal feasible rows thinned to ``members`` by farthest-point sampling in the space of the
    variables divided by ``scales`` (their prior SDs); the medoid is marked ``central``."""
    feasible = rows[rows["feasible"].astype(bool)]
    if feasible.empty:
        raise SpecError("the calibration has no feasible evaluation: no ensemble")
    best = feasible["score"].min()
    near = feasible[feasible["score"] <= best + margin].sort_values(["score", "eval"])
    names = list(scales)
    x = near[names].to_numpy(dtype=float) / np.array([scales[n] for n in names])
    chosen = [0]
    distance = np.linalg.norm(x - x[0], axis=1)
    while len(chosen) < min(members, len(near)):
        k = int(np.argmax(distance))
        if distance[k] == 0.0:
            break
        chosen.append(k)
        distance = np.minimum(distance, np.linalg.norm(x - x[k], axis=1))
    table = near.iloc[chosen].copy().reset_index(drop=True)
    xs = x[chosen]
    pairwise = np.linalg.norm(xs[:, None, :] - xs[None, :, :], axis=2)
    table.insert(0, "member", np.arange(len(table)))
    table.insert(1, "central", np.arange(len(table)) == int(np.argmin(pairwise.mean(axis=1))))
    table.attrs["near_optimal"] = int(len(near))
    return table


def fixed_design_values(overrides: list[str]) -> dict[str, float]:
    """The design.* values a calibration fixes in its base trial (``overrides: [design.X=V]``): every member
    carries them, so its table row alone regenerates its model."""
    fixed = {}
    for item in overrides:
        key, _, value = item.partition("=")
        if key.strip().startswith(DESIGN_PREFIX):
            fixed[key.strip()] = float(value)
    return fixed


def member_design(row: dict[str, Any], topology: str) -> anatomy.Design:
    values = {k[len(DESIGN_PREFIX):]: float(v) for k, v in row.items() if k.startswith(DESIGN_PREFIX)}
    return anatomy.Design(topology=topology).with_values(**values)


def member_models(table_path: Path | str, folder: Path) -> list[Path]:
    """Each member's MJCF (``member_NN.xml`` in ``folder``), from an ``ensemble.csv``."""
    table = read_table(table_path)
    topology = str(table["topology"].iloc[0]) if "topology" in table else anatomy.DEFAULT_TOPOLOGY
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for row in table.to_dict("records"):
        path = folder / f"member_{int(row['member']):02d}.xml"
        write_text(path, exo_model_text(member_design(row, topology)))
        paths.append(path)
    return paths


def read_table(path: Path | str) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"--ensemble {path}: file not found")
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
        raise SpecError(f"--ensemble {path}: not an ensemble table ({type(exc).__name__})") from None
    missing = {"member", "central"} - set(table.columns)
    if missing or not any(c.startswith(DESIGN_PREFIX) for c in table.columns):
        raise SpecError(f"--ensemble {path}: not an ensemble table (needs member, central and design.* columns)")
    return table


def generate_ensemble(config: Path | str, out_dir: Path | str, from_run: Path | str | None = None,
                      workers: int | None = None, progress: bool = False, log=None) -> pd.DataFrame:
    """Run (or read, ``from_run``) the calibration and write the ensemble's table into ``out_dir``."""
    plan = load_ensemble(config)
    calibration = load_optimization(plan.calibration)
    topology = model_topology(resolve_paths(calibration.base_trial, calibration.path.parent)["model"])
    out_dir = Path(out_dir)
    run_dir = Path(from_run) if from_run is not None else out_dir / "calibration"
    if from_run is None:
        run_optimization(plan.calibration, run_dir, workers=workers, progress=progress, log=log)
    rows = pd.read_parquet(run_dir / "metrics.parquet")
    scales = {name: prior.sd for name, prior in calibration.spec.objective.priors.items()}
    scales.update({name: (v.high - v.low) / 4.0 for name, v in calibration.spec.variables.items() if name not in scales})
    table = select_members(rows, scales, plan.spec.members, plan.spec.margin)
    table.insert(2, "topology", topology)
    fixed = fixed_design_values(calibration.spec.overrides)
    for name, value in {**fixed, **plan.spec.set}.items():
        table[name] = float(value)
    keep = (["member", "central", "topology", "eval"] + list(calibration.spec.variables) + list(fixed)
            + list(plan.spec.set)
            + ["objective", "prior_term", "score"]
            + [m for m in calibration.spec.objective.targets]
            + [c.metric for c in calibration.spec.constraints])
    table = table[[c for c in dict.fromkeys(keep) if c in table.columns]]
    with claimed_folder(out_dir, "ensemble") as out:
        write_csv(out / TABLE_FILE, table, index=False)
        write_manifest(out / "manifest.json", plan.spec.model_dump(mode="json"),
                       {"calibration": str(plan.calibration), "calibration_run": str(run_dir),
                        "n_evaluations": int(len(rows)), "n_near_optimal": int(table.attrs.get("near_optimal", 0)),
                        "members": int(len(table))})
    return table
