"""The trade-off of a calibration run with priors: target error against implausibility (the priors'
term), its non-dominated front, and the old calibration's point, as a figure and a printed table.

    python docs/calibration_front.py data/calibrate_plausible docs/figures/calibration_front.png --members

Target term: the objective less the priors' term (sum of weight x squared relative target errors);
prior term: sum of ((x - mean) / sd)^2 over the values. Only feasible evaluations (tracking, reserves
and the plausibility constraints met) are drawn.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

TARGETS = ("mean_muscle_force_N", "mean_exotendon_force_N", "mean_muscle_excitation")


def front(rows: pd.DataFrame) -> pd.DataFrame:
    """The evaluations no other beats on both terms, by rising prior term."""
    ordered = rows.sort_values(["prior_term", "target_term"])
    keep, best = [], np.inf
    for index, row in ordered.iterrows():
        if row["target_term"] < best:
            keep.append(index)
            best = row["target_term"]
    return ordered.loc[keep]


def default_point(spec: dict) -> tuple[float, float] | None:
    """(prior term, target term) of the default model's [CAL] values (the ensemble's central member) under
    ``spec``'s objective, from the metrics the calibration record holds."""
    from fingerexo_cli.model import anatomy

    entry = json.loads(anatomy.CALIBRATION_FILE.read_text())["topologies"].get(anatomy.DEFAULT_TOPOLOGY)
    if entry is None:
        return None
    values = {**anatomy.Design().as_dict(), **entry["values"]}
    prior = sum(((values[k.removeprefix("design.")] - p["mean"]) / p["sd"]) ** 2
                for k, p in spec["objective"]["priors"].items())
    target = sum(t["weight"] * ((entry["metrics"][m] - t["value"]) / t["value"]) ** 2
                 for m, t in spec["objective"]["targets"].items())
    return float(prior), float(target)


def main(run_dir: str, figure: str) -> None:
    run = Path(run_dir)
    rows = pd.read_parquet(run / "metrics.parquet")
    spec = json.loads((run / "manifest.json").read_text())["spec"]
    targets = spec["objective"]["targets"]
    feasible = rows[rows["feasible"]].copy()
    feasible["target_term"] = feasible["objective"] - feasible["prior_term"]
    edge = front(feasible)
    print(f"{run}: {len(rows)} evaluations, {len(feasible)} feasible; the front:")
    print("prior term | target term | " + " | ".join(f"{t} (target {targets[t]['value']:g})" for t in TARGETS))
    for _, r in edge.iterrows():
        print(f"{r['prior_term']:.2f} | {r['target_term']:.3f} | "
              + " | ".join(f"{r[t]:.4g} ({100 * (r[t] / targets[t]['value'] - 1):+.0f} %)" for t in TARGETS))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.scatter(feasible["prior_term"], feasible["target_term"], s=8, color="0.7", label="feasible evaluations")
    ax.plot(edge["prior_term"], edge["target_term"], "o-", color="C0", label="non-dominated front")
    ensemble = Path(__file__).resolve().parents[1] / "models" / "ensemble_plausible.csv"
    if ensemble.is_file() and "--members" in sys.argv[3:]:
        members = pd.read_csv(ensemble)
        ax.plot(members["prior_term"], members["objective"] - members["prior_term"], "s", mfc="none", color="C2",
                ms=6, label="ensemble members")
    shipped = default_point(spec)
    if shipped is not None:
        ax.plot(*shipped, "x", color="C3", ms=9, mew=2, label="default model (the ensemble's central member)")
        print(f"default [CAL] values: prior term {shipped[0]:.2f}, target term {shipped[1]:.4f}")
    within = 3 * targets[TARGETS[0]]["weight"] * 0.25 ** 2
    ax.axhline(within, color="C3", lw=0.8, ls="--", label="all three targets 25 % off")
    ax.set_xlabel("prior term  sum ((x - mean) / sd)^2")
    ax.set_ylabel("target term  sum w ((m - target) / target)^2")
    ax.set_yscale("log")
    ax.set_ylim(bottom=min(1e-3, ax.get_ylim()[0]))
    ax.set_title("Calibration with priors and plausibility constraints")
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=120)
    print(f"wrote {figure}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
