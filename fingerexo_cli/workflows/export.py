"""``fingerexo export SERIES.h5``: a stored result's time series as OpenSim storage files or a CSV table,
after the fact, for any run, sweep case or experiment variant.

* ``--to sto``: ``states.sto``, ``controls.sto`` and ``actuator_forces.sto``, as ``fingerexo run --sto``
  writes them (the model file and the reserves' optimal torque are read from the folder's manifest);
* ``--to mot``: ``motion.mot``, the tracked joints' angles (OpenSim's inverse-kinematics format, degrees);
* ``--to csv``: one table, ``time_s`` then a column ``<dataset>.<name>`` per series column
  (``q_rad.mcp``, ``force_N.TFD``, ...), every sample kept.

Every format keeps every sample, and the states (.sto states, .mot, the CSV's last row) end with the
state at the trial's last time; controls and forces have one row per control interval.

A file with one trial needs no ``--case``; a sweep's or an experiment's names the group (its case id
or variant name).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from fingerexo_cli.errors import DataError, SpecError
from fingerexo_cli.io.opensim import write_motion, write_trial_sto
from fingerexo_cli.io.store import committed_folder, read_series, write_csv, final_path

FORMATS = ("sto", "mot", "csv")
DEFAULT_RESERVE_TORQUE_NM = 0.001        # the trial spec's default (config.trial.CMCSettings)


def _group(series_path: Path, case: str | None):
    try:
        groups = read_series(series_path)
    except OSError as exc:
        raise DataError(f"{series_path}: not a readable series file: {exc}") from None
    if not groups:
        raise DataError(f"{series_path}: no time series in it")
    if case is None:
        if len(groups) > 1:
            names = sorted(groups)
            raise SpecError(f"--case: {series_path} holds {len(groups)} trials; name one (e.g. {names[0]}"
                            f"{', ' + names[1] if len(names) > 1 else ''})")
        case = next(iter(groups))
    if case not in groups:
        raise SpecError(f"--case {case!r}: not in {series_path} (it holds {len(groups)}: "
                        f"{', '.join(sorted(groups)[:5])}{', ...' if len(groups) > 5 else ''})")
    return case, groups[case]


def _trial_of(series_path: Path) -> dict:
    """The trial that made the series (model, reserve torque), from the manifest beside it."""
    manifest = series_path.with_name("manifest.json")
    try:
        body = json.loads(manifest.read_text())
    except (OSError, ValueError):
        raise DataError(f"{manifest}: missing or unreadable; --to sto needs the model the series came from") from None
    trial = body.get("base_trial") or body.get("spec") or {}
    return trial if isinstance(trial, dict) else {}


def table_of(arrays: dict[str, np.ndarray], attrs: dict[str, list[str]]) -> pd.DataFrame:
    """The series as one table: time_s, then ``<dataset>.<column>`` for each column of each dataset."""
    time = np.asarray(arrays["time_s"], dtype=float)
    columns = {"time_s": time}
    for name, values in arrays.items():
        if name == "time_s" or name.startswith("final_"):
            continue
        values = np.asarray(values, dtype=float).reshape(len(time), -1)
        labels = attrs.get(name) or [str(k) for k in range(values.shape[1])]
        for k, label in enumerate(labels):
            columns[f"{name}.{label}"] = values[:, k]
    table = pd.DataFrame(columns)
    if "final_time_s" in arrays:           # the end state as the last row; what has no end value is empty
        end = {"time_s": float(np.ravel(arrays["final_time_s"])[0])}
        for name, values in arrays.items():
            if name.startswith("final_") and name != "final_time_s":
                base = name.removeprefix("final_")
                for label, value in zip(attrs.get(name) or [], np.ravel(values)):
                    end[f"{base}.{label}"] = float(value)
        if not len(time) or end["time_s"] > time[-1]:
            table = pd.concat([table, pd.DataFrame([end])], ignore_index=True)
    return table


def export_series(series_path: Path | str, out: Path | str, to: str = "sto", case: str | None = None) -> list[Path]:
    """Write the series of ``case`` (or the file's only trial) in ``out`` as ``to``; returns the files."""
    series_path = Path(series_path)
    if to not in FORMATS:
        raise SpecError(f"--to {to!r}: must be one of {', '.join(FORMATS)}")
    if not series_path.is_file():
        raise DataError(f"{series_path}: file not found")
    name, (arrays, attrs) = _group(series_path, case)
    if "time_s" not in arrays:
        raise DataError(f"{series_path}: group {name or '/'!r} has no time_s")
    if to in ("sto", "mot"):
        trial = _trial_of(series_path)
        model = trial.get("model")
        if not model or not Path(model).is_file():
            raise DataError(f"{series_path.with_name('manifest.json')}: the model {model!r} it names is not a file")
        reserve = float((trial.get("cmc") or {}).get("reserve_torque_Nm", DEFAULT_RESERVE_TORQUE_NM))
    with committed_folder(out, "export") as folder:
        if to == "csv":
            files = [write_csv(folder / f"{name or 'trial'}.csv", table_of(arrays, attrs), index=False)]
        elif to == "mot":
            files = [write_motion(folder / "motion.mot", arrays, attrs, model)]
        else:
            files = write_trial_sto(folder, arrays, attrs, model, reserve)
        return [final_path(f) for f in files]
