"""Print the virtual experiments of a `fingerexo reproduce` run (its `experiments/NAME/` folders) as the
README's Markdown table: Eq. 7 as % of the healthy mean, Eq. 8, Eq. 9 per joint, the active muscle force,
the share of the trial an excitation bound binds, the range stops' largest torque share, the status.

    python docs/experiments_table.py results/reproduce
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

ORDER = ("weak_fdsi", "weak_fdsi_excitation", "hypertonicity", "imbalance", "contracture", "recovery")


def main(folder: str) -> None:
    root = Path(folder) / "experiments"
    print("| experiment / variant | Eq. 7 muscles | Eq. 7 exotendons | Eq. 8 | Eq. 9 MCP, PIP, DIP (°) "
          "| active muscle force (N) | bound active | stops' share | status |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in ORDER:
        comparison = pd.read_parquet(root / name / "comparison.parquet")
        metrics = pd.read_parquet(root / name / "metrics.parquet").set_index("variant")
        for c in comparison.to_dict("records"):
            m = metrics.loc[c["variant"]]
            status = m["status"] if m["status"] == "ok" else f"{m['status']}: {m['reason']}"
            bound = "–" if c["bound_active_frac"] != c["bound_active_frac"] else f"{c['bound_active_frac']:.2f}"
            if c.get("no_op"):
                bound += " (no-op)"
            rms = ", ".join(f"{c[f'eq9_rms_deg_{j}']:.2f}" for j in ("mcp", "pip", "dip"))
            print(f"| {name} / {c['variant']} | {c['eq7_muscle_force_change_pct']:+.1f} % | "
                  f"{c['eq7_exotendon_force_change_pct']:+.1f} % | {c['eq8_muscle_excitation_change']:+.4f} | {rms} | "
                  f"{c['active_muscle_force_N']:.2f} | {bound} | {c['limit_torque_share']:.3f} | {status} |")
    healthy = pd.read_parquet(root / ORDER[0] / "metrics.parquet").set_index("variant").loc["healthy"]
    print(f"\nhealthy: RMS {healthy['rms_deg_mcp']:.2f}, {healthy['rms_deg_pip']:.2f}, {healthy['rms_deg_dip']:.2f} deg; "
          f"from {folder}")


if __name__ == "__main__":
    main(sys.argv[1])
