"""Print a `fingerexo fit-moment-arms` run (its `report.json`) as the docs' two Markdown tables: the polynomial
fits of the moment-arm data (R², RMSE) and the model against the fitted curves before and after the fit.

    python docs/fidelity_table.py results/moment_arms
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(folder: str) -> None:
    report = json.loads((Path(folder) / "report.json").read_text())
    fits = report["data_fits"]
    names = [f"{f['muscle']} {f['joint'].upper()}" for f in fits]
    print("| data fit | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    print("| R² | " + " | ".join(f"{f['r2']:.2f}" for f in fits) + " |")
    print("| RMSE (mm) | " + " | ".join(f"{f['rmse_mm']:.2f}" for f in fits) + " |")
    print()
    blocks = [(m, j, v) for m, entry in report["muscles"].items() for j, v in entry["joints"].items()]
    print("| model against the fitted curves, RMSE (mm) | " + " | ".join(f"{m} {j.upper()}" for m, j, _ in blocks) + " |")
    print("|---|" + "---|" * len(blocks))
    print("| before | " + " | ".join(f"{v['rmse_before_mm']:.2f}" for _, _, v in blocks) + " |")
    print("| after | " + " | ".join(f"{v['rmse_after_mm']:.2f}" for _, _, v in blocks) + " |")
    print(f"\n{report['n_parameters_at_bound']} of {len(report['parameters'])} parameters end at a bound; "
          f"the optimiser: {report['optimiser']['model_evaluations']} model evaluations, "
          f"{report['optimiser']['wall_s']:.1f} s")


if __name__ == "__main__":
    main(sys.argv[1])
