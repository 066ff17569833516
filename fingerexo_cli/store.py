"""The only writer of results: Parquet (metrics), HDF5 (time series), JSON (manifest).

Writes are atomic: each file is written to a temporary name in the same folder and renamed.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

PACKAGES = ("fingerexo", "mujoco", "numpy", "scipy", "osqp", "qpsolvers", "pandas", "pyarrow", "h5py", "pydantic")


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def git_revision(folder: Path | None = None) -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder or Path(__file__).parent,
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except Exception:
        return "unknown"


def _atomic(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def write_table(path: Path, rows: list[dict]) -> None:
    tmp = _atomic(path)
    pd.DataFrame(rows).to_parquet(tmp, index=False)
    os.replace(tmp, path)


def write_series(path: Path, groups: dict[str, tuple[dict[str, np.ndarray], dict[str, list[str]]]]) -> None:
    """``groups[name] = (arrays, column names per array)``: one HDF5 group per trial or case."""
    tmp = _atomic(path)
    with h5py.File(tmp, "w") as f:
        for group_name, (arrays, attrs) in groups.items():
            group = f.create_group(group_name) if group_name else f
            for key, value in arrays.items():
                ds = group.create_dataset(key, data=np.asarray(value), compression="gzip", compression_opts=4)
                if key in attrs:
                    ds.attrs["columns"] = json.dumps(list(attrs[key]))
    os.replace(tmp, path)


def write_manifest(path: Path, spec: dict, extra: dict | None = None) -> None:
    tmp = _atomic(path)
    body = {"spec": spec, "versions": package_versions(), "git_revision": git_revision()}
    body.update(extra or {})
    tmp.write_text(json.dumps(body, indent=2, default=str))
    os.replace(tmp, path)
