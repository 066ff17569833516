"""Measured trials: CSV or Parquet with

* ``time`` (s, strictly increasing);
* inputs ``force_<EXOTENDON>`` (N, >= 0: the tension measured at the motor in each of TFD, TFP, TE) and
  optionally ``ctrl_<MUSCLE>`` (excitation in [0, 1]; default 0, a relaxed finger as in passive
  rehabilitation);
* optionally ``force_finger_<EXOTENDON>`` (N, >= 0): the tension a load cell at the finger's end of the
  cable measures. Where it is given, the finger is driven by it (the transmission between motor and
  finger is measured, not modelled), and the transmission itself is identified from the two tensions;
* outputs ``q_<JOINT>`` (rad) for any of the model's joints, inside the joint's range.

Inputs are smooth signals sampled at the trial rate; the replay interpolates them linearly. Anything
else (an unknown column, a time that does not increase, NaN, a negative tension, an angle outside its
joint's range) is a one-line :class:`DataError` naming the file, the column and the row.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd

from fingerexo_cli.errors import DataError
from fingerexo_cli.io.store import written

# MuJoCo's joint limits are soft: under load a phalanx of 1e-6 kg m^2 passes its limit by several
# degrees (the synthetic trials reach -7 deg at DIP). Within this margin of a limit an angle is accepted.
ANGLE_TOLERANCE_RAD = np.deg2rad(10.0)
MIN_SECONDS = 1.0          # the diagnosis differentiates the angles over windows of up to 0.3 s
MAX_TENSION_N = 1.0e4      # a cable tension above this is a unit or logging error, not a finger rig


@dataclass
class MeasuredTrial:
    path: Path
    time_s: np.ndarray
    tension_N: dict[str, np.ndarray]       # exotendon -> tension
    excitation: dict[str, np.ndarray]      # muscle -> excitation
    angle_rad: dict[str, np.ndarray]       # joint -> angle
    finger_tension_N: dict[str, np.ndarray] = field(default_factory=dict)   # exotendon -> load-cell tension

    def to_frame(self) -> pd.DataFrame:
        columns = {"time": self.time_s}
        columns.update({f"force_{k}": v for k, v in self.tension_N.items()})
        columns.update({f"force_finger_{k}": v for k, v in self.finger_tension_N.items()})
        columns.update({f"ctrl_{k}": v for k, v in self.excitation.items()})
        columns.update({f"q_{k}": v for k, v in self.angle_rad.items()})
        return pd.DataFrame(columns)


def _read_frame(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        if path.suffix.lower() == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except Exception as exc:
        raise DataError(f"{path}: cannot read as {'Parquet' if path.suffix.lower() == '.parquet' else 'CSV'}: "
                        f"{' '.join(str(exc).split())}") from None


def read_measured(path: Path | str, model: mujoco.MjModel, exotendons: list[str]) -> MeasuredTrial:
    """Read and validate a measured trial against ``model`` (its joints, muscles and ``exotendons``)."""
    path = Path(path)
    frame = _read_frame(path)
    if frame.empty:
        raise DataError(f"{path}: no rows")
    joints = {model.joint(i).name: i for i in range(model.njnt)}
    actuators = {model.actuator(i).name for i in range(model.nu)}
    muscles = actuators - set(exotendons)
    if "time" not in frame.columns:
        raise DataError(f"{path}: column 'time' is missing")
    for column in frame.columns:
        kind, name = _kind_of(column)
        allowed = {"force": set(exotendons), "force_finger": set(exotendons), "ctrl": muscles, "q": set(joints)}
        if column == "time":
            continue
        if kind not in allowed or name not in allowed[kind]:
            raise DataError(f"{path}: unknown column '{column}' (allowed: time, force_<{'|'.join(exotendons)}>, "
                            f"force_finger_<exotendon>, ctrl_<muscle>, q_<joint>)")
    for column in frame.columns:
        values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float)
        bad = np.nonzero(~np.isfinite(values))[0]
        if bad.size:
            raise DataError(f"{path}: column '{column}', row {bad[0] + 1}: not a finite number")
        frame[column] = values
    time = frame["time"].to_numpy()
    steps = np.nonzero(np.diff(time) <= 0)[0]
    if steps.size:
        raise DataError(f"{path}: column 'time', row {steps[0] + 2}: time does not increase "
                        f"({time[steps[0]]:g} then {time[steps[0] + 1]:g})")
    tension, excitation, angle, finger = {}, {}, {}, {}
    for column in frame.columns:
        kind, name = _kind_of(column)
        values = frame[column].to_numpy()
        if kind in ("force", "force_finger"):
            neg = np.nonzero(values < 0)[0]
            if neg.size:
                raise DataError(f"{path}: column '{column}', row {neg[0] + 1}: negative tension {values[neg[0]]:g} N")
            (tension if kind == "force" else finger)[name] = values
        elif kind == "ctrl":
            out = np.nonzero((values < 0) | (values > 1))[0]
            if out.size:
                raise DataError(f"{path}: column '{column}', row {out[0] + 1}: excitation {values[out[0]]:g} "
                                "outside [0, 1]")
            excitation[name] = values
        elif kind == "q":
            j = joints[name]
            if model.jnt_limited[j]:
                lo, hi = model.jnt_range[j]
                out = np.nonzero((values < lo - ANGLE_TOLERANCE_RAD) | (values > hi + ANGLE_TOLERANCE_RAD))[0]
                if out.size:
                    raise DataError(f"{path}: column '{column}', row {out[0] + 1}: angle {values[out[0]]:g} rad "
                                    f"outside the joint's range [{lo:g}, {hi:g}]")
            angle[name] = values
    if not tension:
        raise DataError(f"{path}: no input column force_<{'|'.join(exotendons)}>")
    missing = [e for e in exotendons if e not in tension]
    if missing:
        raise DataError(f"{path}: column 'force_{missing[0]}' is missing (a measured trial gives every exotendon's "
                        f"tension: {', '.join(exotendons)})")
    if time[-1] - time[0] < MIN_SECONDS:
        raise DataError(f"{path}: {len(time)} rows over {time[-1] - time[0]:g} s; a measured trial needs at least "
                        f"{MIN_SECONDS:g} s of samples")
    for name, values in {**tension, **{f"finger_{k}": v for k, v in finger.items()}}.items():
        high = np.nonzero(values > MAX_TENSION_N)[0]
        if high.size:
            raise DataError(f"{path}: column 'force_{name}', row {high[0] + 1}: tension {values[high[0]]:g} N above "
                            f"{MAX_TENSION_N:g} N (a unit error?)")
    return MeasuredTrial(path, time, tension, excitation, angle, finger)


def _kind_of(column: str) -> tuple[str, str]:
    """('force_finger', TFD) for force_finger_TFD, ('force', TFD) for force_TFD, ('q', mcp), ..."""
    if column.startswith("force_finger_"):
        return "force_finger", column.removeprefix("force_finger_")
    kind, _, name = column.partition("_")
    return kind, name


def write_measured(path: Path | str, trial: MeasuredTrial) -> Path:
    path = Path(path)
    frame = trial.to_frame()
    with written(path) as tmp:
        if path.suffix.lower() == ".parquet":
            frame.to_parquet(tmp, index=False)
        else:
            frame.to_csv(tmp, index=False, float_format="%.9g")
    return path
