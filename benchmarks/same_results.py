"""Do two result folders (of ``fingerexo sweep`` or ``fingerexo run``) hold the same results? Every metric column of ``metrics.parquet`` and every
array of ``series.h5`` must be identical (bit for bit, NaN equal to NaN); timing columns are skipped.

    fingerexo sweep configs/smoke.yaml --out /tmp/before     # on the old revision
    fingerexo sweep configs/smoke.yaml --out /tmp/after      # on the new one
    python benchmarks/same_results.py /tmp/before /tmp/after [--allow-new-columns]

Used to show that a refactor changed no result; exits 1 and names the first differences otherwise.
"""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

TIMING = ("wall_s", "case_wall_s", "build_s")


def _same(x, y) -> bool:
    x, y = np.asarray(x), np.asarray(y)
    return np.array_equal(x, y, equal_nan=x.dtype.kind in "fc" and y.dtype.kind in "fc")


def _datasets(h5: h5py.File) -> list[str]:
    """Every dataset's path in the file, at any depth."""
    found: list[str] = []
    h5.visititems(lambda name, item: found.append(name) if isinstance(item, h5py.Dataset) else None)
    return found


def differences(before: Path, after: Path, allow_new: bool = False) -> list[str]:
    a, b = pd.read_parquet(before / "metrics.parquet"), pd.read_parquet(after / "metrics.parquet")
    out = []
    removed, added = sorted(set(a.columns) - set(b.columns)), sorted(set(b.columns) - set(a.columns))
    if removed or (added and not allow_new):
        out.append(f"columns differ: removed {removed}, added {added}")
    elif added:
        print(f"new metric columns (not compared): {added}")
    if len(a) != len(b):
        out.append(f"rows: {len(a)} vs {len(b)}")
        return out
    for column in (c for c in a.columns if c in b.columns and c not in TIMING):
        x, y = a[column].to_numpy(), b[column].to_numpy()
        same = np.array_equal(x, y, equal_nan=True) if x.dtype.kind in "fiub" else bool((a[column] == b[column]).all())
        if not same:
            out.append(f"metrics.parquet column {column!r}")
    series_a, series_b = before / "series.h5", after / "series.h5"
    if series_a.is_file() != series_b.is_file():
        out.append("series.h5 present in one folder only")
    elif series_a.is_file():
        with h5py.File(series_a) as fa, h5py.File(series_b) as fb:
            names_a, names_b = _datasets(fa), _datasets(fb)
            if sorted(names_a) != sorted(names_b):
                out.append("series.h5 datasets differ")
            for name in sorted(set(names_a) & set(names_b)):      # a sweep's per-case groups, or one run's arrays
                if not _same(fa[name][()], fb[name][()]):
                    out.append(f"series.h5 {name}")
    return out


def main() -> int:
    before, after = map(Path, sys.argv[1:3])
    found = differences(before, after, allow_new="--allow-new-columns" in sys.argv[3:])
    n = len(pd.read_parquet(before / "metrics.parquet"))
    if found:
        print(f"{len(found)} differences between {before} and {after}:\n  " + "\n  ".join(found[:20]))
        return 1
    print(f"same results: {n} cases, every metric and series identical ({before} vs {after})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
