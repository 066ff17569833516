"""Print a `fingerexo sensitivity` run's ranking (its `indices.csv`) as the README's Markdown table: per
metric the first six parameters by mu* (sigma in brackets).

    python docs/sensitivity_table.py results/sensitivity
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

SHORT = {"joints.pip.stiffness_scale": "PIP stiffness", "joints.dip.stiffness_scale": "DIP stiffness",
         "misalignment_mm": "misalignment", "design.spring_post_mm": "spring post",
         "design.exotendon_fpmax": "cable pretension", "design.muscle_f0_scale": "muscle F0",
         "design.wrist_flexion_deg": "wrist angle", "design.tendon_slack_blend": "slack lengths"}


def main(folder: str, top: int = 6) -> None:
    indices = pd.read_csv(Path(folder) / "indices.csv")
    print("| metric | " + " | ".join(f"{k + 1}." for k in range(top)) + " |")
    print("|---|" + "---|" * top)
    for metric, rows in indices.groupby("metric", sort=False):
        rows = rows.sort_values("rank").head(top)
        cells = [f"{SHORT.get(r['parameter'], r['parameter'])} {r['mu_star']:.2g} ({r['sigma']:.2g})"
                 for r in rows.to_dict("records")]
        print(f"| {metric} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1])
