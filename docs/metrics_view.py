"""Print chosen columns of a results folder's ``metrics.parquet`` (the docs' tutorials show runs this way).

    python docs/metrics_view.py results/hand status reserve_ratio 'rms_deg_*' 'peak_spring_force_N_*'

A run's one row is printed as ``metric  value`` lines, a sweep's rows as a table; the patterns are shell
wildcards matched against the column names, in the order given.
"""

from __future__ import annotations

import fnmatch
import sys
from pathlib import Path

import pandas as pd


def main(folder: str, *patterns: str) -> None:
    metrics = pd.read_parquet(Path(folder) / "metrics.parquet")
    columns: list[str] = []
    for pattern in patterns:
        columns += [c for c in metrics.columns if fnmatch.fnmatchcase(c, pattern) and c not in columns]
    table = metrics[columns]
    if len(table) == 1:
        print(table.iloc[0].to_string())
    else:
        print(table.to_string(index=False))


if __name__ == "__main__":
    main(*sys.argv[1:])
