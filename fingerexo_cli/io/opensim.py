"""OpenSim Storage files (.mot, .sto): read, treat as OpenSim's CMC does, and write.

Format: header lines up to ``endheader`` (``name``, ``version=1``, ``nRows``, ``nColumns``,
``inDegrees=yes|no``, free text), a tab- or whitespace-separated column header row that starts with
``time``, then one numeric row per time. OpenSim 4's own ``*_states.sto`` breaks the column header
after ``time`` onto a second line; the reader accepts every non-numeric line after ``endheader`` as
part of the column header.

Desired kinematics are prepared as in OpenSim's CMC tool (CMCTool::run): low-pass filtered
(``lowpass_cutoff_frequency``, 6 Hz in the arm26 tutorial), converted to radians when
``inDegrees=yes``, and fitted with splines whose first and second derivatives give the desired
speeds and accelerations. Two documented differences:

* filter: OpenSim 4.6's CMC pads the record with 60 reflected samples and applies a 50th-order
  windowed-sinc FIR (``Storage::lowpassFIR``); here a 2nd-order Butterworth is run forwards and
  backwards (``scipy.signal.butter`` + ``filtfilt``): a zero-phase, 4th-order response, -6 dB at the
  cut-off, with odd reflection of half the record at each end (``padtype="odd"``). Non-uniformly
  sampled records are first interpolated onto their median time step.
* splines: OpenSim fits GCV quintic splines (``GCVSplineSet(5, ...)``); here an interpolating
  quintic B-spline through the filtered samples (``scipy.interpolate.make_interp_spline(k=5)``, cubic
  for records of fewer than 6 samples).

Every problem with a file raises :class:`DataError` with one line naming the file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from scipy.signal import butter, filtfilt

from fingerexo_cli.errors import DataError, ModelError, SpecError
from fingerexo_cli.io.store import write_text

_SPLIT = re.compile(r"\t+|\s+")


@dataclass(frozen=True)
class Storage:
    """One storage file: ``time`` (s) and ``columns`` (as in the file: degrees if ``in_degrees``)."""

    path: Path
    name: str
    time: np.ndarray
    columns: dict[str, np.ndarray]
    in_degrees: bool
    header: dict[str, str] = field(default_factory=dict)

    @property
    def labels(self) -> list[str]:
        return list(self.columns)


def _tokens(line: str) -> list[str]:
    return [t for t in _SPLIT.split(line.strip()) if t]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_storage(path: Path | str) -> Storage:
    """Parse a .mot/.sto file. Raises :class:`DataError` (one line naming the file) when it is missing,
    has no ``endheader``, no ``time`` column, a row of the wrong length, a non-numeric value or a
    time that does not increase."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as exc:
        raise DataError(f"{path}: cannot read: {exc.strerror or exc}") from None
    end = next((i for i, line in enumerate(lines) if line.strip().lower() == "endheader"), None)
    if end is None:
        raise DataError(f"{path}: no 'endheader' line: not an OpenSim storage file")
    header: dict[str, str] = {}
    name = lines[0].strip() if end > 0 and "=" not in lines[0] else path.stem
    for line in lines[:end]:
        if "=" in line:
            key, value = line.split("=", 1)
            header[key.strip()] = value.strip()
    in_degrees_text = header.get("inDegrees", "no").strip().lower()
    if in_degrees_text not in ("yes", "no"):
        raise DataError(f"{path}: inDegrees must be 'yes' or 'no', got {header['inDegrees']!r}")

    body = [(i, line) for i, line in enumerate(lines[end + 1:], start=end + 2) if line.strip()]
    labels: list[str] = []
    k = 0
    while k < len(body) and not _is_number(_tokens(body[k][1])[0]):
        labels += _tokens(body[k][1])
        k += 1
    if not labels or labels[0].lower() != "time":
        raise DataError(f"{path}: the column header after 'endheader' must start with 'time', got "
                        f"{' '.join(labels[:3]) or 'no header'!r}")
    if len(set(labels)) != len(labels):
        dup = sorted({x for x in labels if labels.count(x) > 1})
        raise DataError(f"{path}: duplicate column names {dup}")
    rows = []
    for lineno, line in body[k:]:
        tokens = _tokens(line)
        if len(tokens) != len(labels):
            raise DataError(f"{path}: line {lineno}: {len(tokens)} values for {len(labels)} columns")
        try:
            rows.append([float(t) for t in tokens])
        except ValueError:
            bad = next(t for t in tokens if not _is_number(t))
            raise DataError(f"{path}: line {lineno}: non-numeric value {bad!r}") from None
    if not rows:
        raise DataError(f"{path}: no data rows after the column header")
    data = np.asarray(rows, dtype=float)
    if not np.all(np.isfinite(data)):
        lineno = body[k + int(np.where(~np.isfinite(data).all(axis=1))[0][0])][0]
        raise DataError(f"{path}: line {lineno}: non-finite value")
    time = data[:, 0]
    steps = np.diff(time)
    if np.any(steps <= 0):
        j = int(np.argmax(steps <= 0)) + 1
        raise DataError(f"{path}: line {body[k + j][0]}: time {time[j]:g} s does not increase "
                        f"(previous {time[j - 1]:g} s)")
    columns = {label: data[:, c] for c, label in enumerate(labels) if c > 0}
    return Storage(path=path, name=name, time=time, columns=columns, in_degrees=in_degrees_text == "yes",
                   header=header)


def time_range(path: Path | str) -> tuple[float, float]:
    """First and last time of a storage file, s."""
    storage = read_storage(path)
    return float(storage.time[0]), float(storage.time[-1])


def lowpass(time: np.ndarray, values: np.ndarray, cutoff_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-phase low-pass filter along axis 0 (see the module docstring). Returns ``(time, values)``,
    on a uniform grid if the input was not uniformly sampled. ``cutoff_hz <= 0``: no filtering."""
    time = np.asarray(time, dtype=float)
    values = np.asarray(values, dtype=float)
    if cutoff_hz is None or cutoff_hz <= 0 or len(time) < 4:
        return time, values
    steps = np.diff(time)
    dt = float(np.median(steps))
    if np.ptp(steps) > 1e-6 * dt:
        grid = time[0] + dt * np.arange(int(np.floor((time[-1] - time[0]) / dt + 1e-9)) + 1)
        values = np.stack([np.interp(grid, time, v) for v in np.atleast_2d(values.T)], axis=-1).reshape(
            (len(grid),) + values.shape[1:])
        time = grid
    nyquist = 0.5 / dt
    if cutoff_hz >= nyquist:
        return time, values
    b, a = butter(2, cutoff_hz / nyquist)
    padlen = min(len(time) - 1, max(len(time) // 2, 3 * max(len(a), len(b))))
    return time, filtfilt(b, a, values, axis=0, padtype="odd", padlen=padlen)


ABSOLUTE_COORDINATE = re.compile(r"/jointset/[^/]+/([^/]+)/value")


def coordinate_of(label: str) -> str | None:
    """The coordinate a column holds: OpenSim 4's absolute state label
    ``/jointset/<joint>/<coordinate>/value`` gives ``<coordinate>``; any other absolute label (speeds,
    muscle states) is not a coordinate (None); a plain label (IK .mot, OpenSim 3) is its own name."""
    match = ABSOLUTE_COORDINATE.fullmatch(label)
    if match:
        return match.group(1)
    return None if label.startswith("/") else label


def select_columns(storage: Storage, columns: dict[str, str] | None) -> dict[str, str]:
    """Model joint -> file column: ``columns`` as given (a column may be named by its label or, for
    OpenSim 4 absolute labels, by its coordinate), or every coordinate column of the file under its
    coordinate's name."""
    if columns is None:
        return {coordinate_of(label): label for label in storage.labels if coordinate_of(label)}
    by_coordinate = {coordinate_of(label): label for label in storage.labels if coordinate_of(label)}
    columns = {joint: col if col in storage.columns else by_coordinate.get(col, col) for joint, col in columns.items()}
    missing = [col for col in columns.values() if col not in storage.columns]
    if missing:
        raise DataError(f"{storage.path}: no column {missing[0]!r} (trajectory.columns); the file has "
                        f"{storage.labels}")
    return dict(columns)


def motion_joints(trajectory) -> list[str]:
    """The joints a trajectory spec gives a reference for: its Eq. 1 joints and couplings, or its motion
    file's coordinates; and its held joints."""
    if getattr(trajectory, "file", None):
        moving = list(select_columns(read_storage(trajectory.file), trajectory.columns))
    else:
        moving = [*trajectory.joints, *trajectory.coupled]
    return moving + [j for j in trajectory.held_deg if j not in moving]


def model_joints(model_path: Path | str) -> dict[str, str]:
    """Joint name -> type ('hinge', 'slide', 'ball', 'free') of an MJCF file (parsed, not compiled)."""
    try:
        spec = mujoco.MjSpec.from_file(str(model_path))
    except Exception as exc:
        raise ModelError(f"{model_path}: cannot load MJCF: {str(exc).splitlines()[0]}") from None
    kinds = {mujoco.mjtJoint.mjJNT_HINGE: "hinge", mujoco.mjtJoint.mjJNT_SLIDE: "slide",
             mujoco.mjtJoint.mjJNT_BALL: "ball", mujoco.mjtJoint.mjJNT_FREE: "free"}
    return {j.name: kinds.get(j.type, "other") for j in spec.joints if j.name}


def check_motion_file(trajectory, model_path: Path | str, source: Path | str = "spec") -> None:
    """Before a trial: the motion file of ``trajectory`` parses, every coordinate it supplies is a
    1-dof joint of the model, and ``held_deg`` joints are neither missing nor also in the file.
    Raises :class:`DataError` (file problems) or :class:`SpecError` (spec problems)."""
    storage = read_storage(trajectory.file)
    mapping = select_columns(storage, trajectory.columns)
    joints = model_joints(model_path)
    for joint, column in mapping.items():
        if joint not in joints:
            where = f"column {column!r}" + (f" (trajectory.columns.{joint})" if column != joint else "")
            raise DataError(f"{storage.path}: {where}: the model {Path(model_path).name} has no joint "
                            f"{joint!r}")
        if joints[joint] not in ("hinge", "slide"):
            raise DataError(f"{storage.path}: column {column!r}: joint {joint!r} is a {joints[joint]} "
                            f"joint; only hinge and slide joints can be tracked")
        if joints[joint] == "slide" and storage.in_degrees:
            raise DataError(f"{storage.path}: column {column!r}: slide joint {joint!r} in a file with "
                            f"inDegrees=yes (only all-rotational files are converted)")
    user_held = "held_deg" in trajectory.model_fields_set      # the default names the rocking links' joints
    for joint in trajectory.held_deg:
        if joint in mapping:
            raise SpecError(f"{source}: field 'trajectory.held_deg': joint {joint!r} is also in the "
                            f"motion file {storage.path.name}")
        if joint not in joints and user_held:
            raise SpecError(f"{source}: field 'trajectory.held_deg': the model has no joint {joint!r}")


# ---------------------------------------------------------------------------------------- writing


def _format(value: float) -> str:
    return f"{value:.8f}" if np.isfinite(value) else "nan"


def write_sto(path: Path | str, time: np.ndarray, columns: dict[str, np.ndarray], name: str,
              in_degrees: bool) -> Path:
    """Write an OpenSim storage file (``name``, ``version=1``, ``nRows``, ``nColumns`` incl. time,
    ``inDegrees``, ``endheader``, tab-separated). ``columns`` must be in the stated unit. Atomic."""
    path = Path(path)
    time = np.asarray(time, dtype=float).ravel()
    labels = list(columns)
    for label in labels:
        if not label or any(c.isspace() for c in label):
            raise DataError(f"{path}: column name {label!r} is empty or contains white space")
    data = [np.asarray(columns[label], dtype=float).ravel() for label in labels]
    for label, values in zip(labels, data):
        if values.shape != time.shape:
            raise DataError(f"{path}: column {label!r} has {values.size} values for {time.size} times")
    lines = [name, "version=1", f"nRows={time.size}", f"nColumns={len(labels) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(["time", *labels])]
    table = np.column_stack([time, *data]) if data else time[:, None]
    lines += ["\t".join(_format(v) for v in row) for row in table]
    return write_text(path, "\n".join(lines) + "\n")


def write_trial_sto(out: Path | str, series: dict[str, np.ndarray], attrs: dict[str, list[str]],
                    model_path: Path | str, reserve_torque_Nm: float) -> list[Path]:
    """``fingerexo run --sto`` / ``export --to sto``: ``states.sto`` (q in degrees for hinge joints and
    speeds per tracked joint, then per hinge or slide joint the CMC did not track, activation and fibre length (m) per muscle; every interval's start and the
    end state at the trial's last time), ``controls.sto`` (excitation per actuator, reserve controls =
    torque / optimal torque) and ``actuator_forces.sto`` (tendon force per actuator, N; joint actuators'
    torque, N m; reserve torques, N m), one row per control interval. Speeds are the time derivative of
    the sampled angles (the series holds no velocities)."""
    out = Path(out)
    time, q, tracked = state_samples(series, attrs)
    kinds = model_joints(model_path)
    qd = np.gradient(q, time, axis=0) if len(time) > 1 else np.zeros_like(q)
    # the joints the CMC did not track (free fingers, joints an equality couples) from every joint's angle
    others = [(k, j) for k, j in enumerate(attrs.get("joint_angle_rad", [])) if j not in tracked]
    if others:
        q = np.column_stack([q, *[_with_end(series, "joint_angle_rad", k, len(time)) for k, _ in others]])
        qd = np.gradient(q, time, axis=0) if len(time) > 1 else np.zeros_like(q)
    joints = [*tracked, *[j for _, j in others]]
    states: dict[str, np.ndarray] = {}
    for k, joint in enumerate(joints):
        rotational = kinds.get(joint, "hinge") == "hinge"
        states[joint] = np.rad2deg(q[:, k]) if rotational else q[:, k]
    for k, joint in enumerate(joints):
        rotational = kinds.get(joint, "hinge") == "hinge"
        states[f"{joint}_u"] = np.rad2deg(qd[:, k]) if rotational else qd[:, k]
    for key, suffix in (("activation", "activation"), ("fiber_length_m", "fiber_length")):
        for k, name in enumerate(attrs.get(key, [])):
            states[f"{name}.{suffix}"] = _with_end(series, key, k, len(time))
    n = len(series["time_s"])
    control_time = np.asarray(series["time_s"], dtype=float)
    actuators = attrs.get("excitation", [])
    reserves = attrs.get("reserve_torque_Nm", [])
    reserve_torque = np.asarray(series.get("reserve_torque_Nm", np.zeros((n, 0))), dtype=float)
    controls = {name: series["excitation"][:, k] for k, name in enumerate(actuators)}
    forces = {name: series["force_N"][:, k] for k, name in enumerate(attrs.get("force_N", []))}
    forces.update({name: series["torque_Nm"][:, k] for k, name in enumerate(attrs.get("torque_Nm", []))})
    for k, joint in enumerate(reserves):
        controls[f"reserve_{joint}"] = reserve_torque[:, k] / reserve_torque_Nm
        forces[f"reserve_{joint}"] = reserve_torque[:, k]
    time_c = control_time
    return [write_sto(out / "states.sto", time, states, "states", in_degrees=True),
            write_sto(out / "controls.sto", time_c, controls, "controls", in_degrees=False),
            write_sto(out / "actuator_forces.sto", time_c, forces, "ActuatorForces", in_degrees=False)]


def state_samples(series: dict[str, np.ndarray], attrs: dict[str, list[str]]):
    """``(time_s, q_rad[sample, joint], joints)`` of a stored trial: every interval's start and, where the
    series has it (``final_*``), the state at the trial's end."""
    time = np.asarray(series["time_s"], dtype=float)
    tracked = list(attrs.get("q_rad", []))
    q = np.asarray(series["q_rad"], dtype=float).reshape(len(time), len(tracked))
    if "final_time_s" in series and "final_q_rad" in series:
        end = float(np.ravel(series["final_time_s"])[0])
        if not len(time) or end > time[-1] + 1e-12:
            time = np.append(time, end)
            q = np.vstack([q, np.asarray(series["final_q_rad"], dtype=float).reshape(1, len(tracked))])
    return time, q, tracked


def _with_end(series: dict[str, np.ndarray], key: str, k: int, n_states: int) -> np.ndarray:
    """Column ``k`` of ``series[key]`` with its end-state value appended where the states have the end row."""
    values = np.asarray(series[key][:, k], dtype=float)
    if n_states == len(values) + 1:
        final = series.get(f"final_{key}")
        values = np.append(values, np.ravel(final)[k] if final is not None else values[-1] if len(values) else np.nan)
    return values


def write_motion(path: Path | str, series: dict[str, np.ndarray], attrs: dict[str, list[str]],
                 model_path: Path | str) -> Path:
    """An OpenSim motion (.mot, inDegrees=yes for hinge joints): the tracked joints' angles at every
    sample and at the trial's end, the format of OpenSim's inverse kinematics output."""
    time, q, tracked = state_samples(series, attrs)
    kinds = model_joints(model_path)
    columns = {j: (np.rad2deg(q[:, k]) if kinds.get(j, "hinge") == "hinge" else q[:, k]) for k, j in enumerate(tracked)}
    return write_sto(path, time, columns, Path(path).stem, in_degrees=True)
