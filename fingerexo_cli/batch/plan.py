"""The planning step: specs checked against the files and models they name, before anything runs.

Validation of a spec (:mod:`fingerexo_cli.config`) never opens a file; here a trial's model file must
exist, its motion file must parse and name joints of the model, and a study's every case is built once
per distinct set of names (one model build per signature), so bad input never touches existing results.
Every error is one line naming the file and the field.

* trials: :func:`trial_from_dict`, :func:`load_trial`, :func:`read_trial_dict`;
* studies: :func:`load_study` -> :class:`StudyPlan` (spec, base trial, cases, validated trials);
* specs built on a base trial (optimise, sensitivity): :func:`load_base`, :func:`trial_with`,
  :func:`check_corners`, :func:`metric_names`, :func:`check_metrics`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from pydantic import ValidationError

from fingerexo_cli.batch.cases import Case, expand_cases, format_params
from fingerexo_cli.config.base import (apply_overrides, describe_validation_error, read_yaml, resolve_paths,
                                       set_path, validate_as)
from fingerexo_cli.config.pathology import apply_pathologies
from fingerexo_cli.config.study import InlineTrial, StudySpec, is_study_dict, study_spec_from_dict
from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.errors import FingerexoError, SpecError
from fingerexo_cli.io.opensim import check_motion_file, time_range
from fingerexo_cli.model.build import build_model
from fingerexo_cli.sim.cmc.qp import BUILT_IN_SOLVERS, installed_solvers
from fingerexo_cli.sim.reference import reference_from_spec
from fingerexo_cli.sim.trial import run_trial

# Columns of a finished case that are not metrics of the model (not allowed in objective or constraints).
NOT_METRICS = ("status", "reason")


# --- trials ------------------------------------------------------------------------------------------


def with_file_times(data: dict[str, Any], source: Path | str) -> dict[str, Any]:
    """A trial mapping whose ``trajectory.file`` is set, with ``start_s`` (and ``end_s`` when neither it
    nor ``duration_s`` is given) read from the file: its first and last time."""
    trajectory = data.get("trajectory")
    if not isinstance(trajectory, dict) or not trajectory.get("file"):
        return data
    needs_start = trajectory.get("start_s") is None
    needs_end = trajectory.get("end_s") is None and trajectory.get("duration_s") is None
    if not (needs_start or needs_end):
        return data
    first, last = time_range(trajectory["file"])
    filled = dict(trajectory)
    if needs_start:
        filled["start_s"] = first
    if needs_end:
        filled["end_s"] = last
    return {**data, "trajectory": filled}


def trial_from_dict(data: dict[str, Any], source: Path | str, folder: Path) -> TrialSpec:
    """Validate a trial mapping (paths relative to ``folder``) and check its model and motion files."""
    data = resolve_paths(data, folder)
    spec = validate_as(TrialSpec, with_file_times(data, source), source)
    if not spec.model.is_file():
        raise SpecError(f"{source}: field 'model': model file not found: {spec.model}")
    if spec.trajectory.file:
        check_motion_file(spec.trajectory, spec.model, source)
    return spec


def load_trial(path: Path, overrides: list[str] | None = None) -> TrialSpec:
    """Read a trial YAML, apply ``KEY=VALUE`` edits, and validate it (as ``fingerexo run --set``).

    Parameters
    ----------
    path : Path or str
        Trial YAML; its relative paths (``model:``, a motion file) are taken from its folder.
    overrides : list of str, optional
        Dotted ``KEY=VALUE`` edits applied before validation, e.g. ``["k3=600", "cmc.interval_s=0.005"]``
        (stiffness in N/m, times in s, as the fields' units).

    Returns
    -------
    TrialSpec
        The validated spec (defaults not yet fitted to the model: :func:`build_model` does that).

    Raises
    ------
    SpecError
        Unknown key, wrong type or value out of range, named by file and field; a missing or unreadable file.

    Examples
    --------
    >>> from fingerexo_cli import load_trial
    >>> trial = load_trial("configs/healthy.yaml", ["trajectory.duration_s=2"])
    >>> trial.trajectory.duration_s
    2.0
    """
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides or [], TrialSpec)
    return trial_from_dict(data, path, path.parent)


def read_trial_dict(path: Path, overrides: list[str] | None = None) -> dict[str, Any]:
    """A trial YAML as a mapping with relative paths resolved (for studies that edit it before
    validation); validate it with :func:`trial_from_dict`."""
    path = Path(path)
    return resolve_paths(apply_overrides(read_yaml(path), overrides or [], TrialSpec), path.parent)


# --- studies -----------------------------------------------------------------------------------------


@dataclass
class StudyPlan:
    """A validated study: its spec, the base trial mapping, the cases and their validated trial specs."""

    path: Path
    spec: StudySpec
    base_trial: dict[str, Any]
    cases: list[Case]
    trials: list[TrialSpec]

    @property
    def folder(self) -> Path:
        return self.path.parent


def raw_trial(spec: StudySpec, path: Path) -> tuple[dict[str, Any], str]:
    """The base trial mapping (relative paths resolved) and the name to blame for errors in it."""
    if isinstance(spec.trial, str):
        trial_path = Path(spec.trial).expanduser()
        trial_path = trial_path if trial_path.is_absolute() else path.parent / trial_path
        if not trial_path.is_file():
            raise SpecError(f"{path}: field 'trial': trial file not found: {trial_path}")
        data = read_trial_dict(trial_path)
        if is_study_dict(data):
            raise SpecError(f"{path}: field 'trial': {trial_path} is a study, not a trial")
        return data, str(trial_path)
    return resolve_paths(dict(spec.trial), path.parent), str(path)


def check_trial(data: dict[str, Any], source: str, folder: Path) -> TrialSpec:
    """Everything a trial mapping can be checked for without running it: fields (TrialSpec), the model
    file, and the names the model must have."""
    trial = trial_from_dict(data, source, folder)
    check_trial_against_model(trial, source)
    return trial


def check_base_trial(spec: StudySpec, path: Path, data: dict[str, Any], source: str) -> None:
    """Validate the base trial on its own, naming its file (or ``trial.<field>`` when inline)."""
    if isinstance(spec.trial, str):
        check_trial(data, source, Path(source).parent)
        return
    try:
        InlineTrial.model_validate({"trial": data})
    except ValidationError as exc:
        raise SpecError(describe_validation_error(path, exc)) from None
    try:
        check_trial(data, str(path), path.parent)
    except FingerexoError as exc:    # the field is inside the study's 'trial' mapping
        text = str(exc).replace(f"{path}: field '", f"{path}: field 'trial.", 1)
        raise type(exc)(text) from None


def with_overrides(spec: StudySpec, path: Path, data: dict[str, Any]) -> dict[str, Any]:
    for k, text in enumerate(spec.overrides):
        try:
            data = apply_overrides(data, [text], TrialSpec)
        except SpecError as exc:
            raise SpecError(f"{path}: field 'overrides.{k}': {exc}") from None
    return data


def _locate_case_error(spec: StudySpec, path: Path, raw: dict, raw_source: str, base: dict,
                       case_error: FingerexoError) -> FingerexoError:
    """A case failed validation: blame the base trial, then the overrides, then the pathology edits,
    and only then the case's sweep values (the first of these that fails on its own)."""
    try:
        check_base_trial(spec, path, raw, raw_source)
    except FingerexoError as exc:
        return exc
    try:
        check_trial(base, f"{path} (overrides)", path.parent)
    except FingerexoError as exc:
        return exc
    if spec.pathology:
        try:
            edited = apply_pathologies(base, [p.as_dict() for p in spec.pathology], str(path)).trial
            check_trial(edited, f"{path} (pathology)", path.parent)
        except FingerexoError as exc:
            return exc
    return case_error


def _name_signature(data: Any) -> Any:
    """The names a trial mapping uses (keys, strings; numbers dropped): cases with the same signature
    either all pass or all fail the model's name checks, so one model build per signature suffices."""
    if isinstance(data, dict):
        return tuple(sorted((str(k), _name_signature(v)) for k, v in data.items()))
    if isinstance(data, (list, tuple)):
        return tuple(_name_signature(v) for v in data)
    return data if isinstance(data, str) else None


RANGE_TOLERANCE_DEG = 0.1     # a reference may touch a range end (a filtered motion file: overshoot by a hair)


def joint_ranges(model: mujoco.MjModel) -> dict[str, tuple[float, float, bool]]:
    """``{joint: (lo, hi, rotational)}`` of the model's limited hinge and slide joints (rad or m)."""
    ranges = {}
    for j in range(model.njnt):
        kind = int(model.jnt_type[j])
        if model.jnt_limited[j] and kind in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            lo, hi = model.jnt_range[j]
            ranges[model.joint(j).name] = (float(lo), float(hi), kind == int(mujoco.mjtJoint.mjJNT_HINGE))
    return ranges


def check_reference_in_range(trial: TrialSpec, ranges: dict[str, tuple[float, float, bool]], source: str) -> None:
    """Refuse a reference that asks a joint for an angle outside its range (one line: the joint, how far
    the reference takes it, the range): a stop, not the muscles, would then decide the motion."""
    reference = reference_from_spec(trial.trajectory)
    duration = trial.trajectory.duration_s
    t = np.linspace(0.0, duration, max(2, int(np.ceil(duration / 0.005)) + 1))
    q = reference.evaluate(t)[0]
    trajectory = trial.trajectory
    for k, joint in enumerate(reference.joints):
        if joint not in ranges:
            continue
        lo, hi, rotational = ranges[joint]
        scale, unit = (180.0 / np.pi, "deg") if rotational else (1000.0, "mm")
        tolerance = RANGE_TOLERANCE_DEG / scale if rotational else 1e-4
        low, high = float(q[:, k].min()), float(q[:, k].max())
        if low >= lo - tolerance and high <= hi + tolerance:
            continue
        field = next((f"trajectory.{part}.{joint}" for part in ("joints", "coupled", "held_deg")
                      if joint in getattr(trajectory, part)), "trajectory.file")
        worst = low if lo - low > high - hi else high
        raise SpecError(f"{source}: field '{field}': the reference takes {joint} to {worst * scale:.1f} {unit}, "
                        f"outside its range [{lo * scale:.4g}, {hi * scale:.4g}] {unit}: a range stop, not the "
                        "actuators, would hold it there")


def check_trial_against_model(trial: TrialSpec, source: str) -> dict[str, tuple[float, float, bool]]:
    """Names the model must have (actuators, tendons, joints): build it once; the reference must cover
    every weighted joint and stay inside every joint's range. Returns the model's joint ranges."""
    built = build_model(trial, source=source)
    trial = built.trial
    ranges = joint_ranges(built.model)
    check_reference_in_range(trial, ranges, source)
    joints = reference_from_spec(trial.trajectory).joints
    missing = [j for j in trial.cmc.weights if j not in joints]
    if missing:
        raise SpecError(f"{source}: field 'cmc.weights': joints {missing} have no reference trajectory")
    if trial.cmc.solver not in BUILT_IN_SOLVERS and trial.cmc.solver not in installed_solvers():
        raise SpecError(f"{source}: field 'cmc.solver': {trial.cmc.solver!r} is not an installed QP solver; "
                        f"installed: {', '.join(installed_solvers())}")
    untracked = [j for j in trial.aggregate_joints or [] if j not in trial.cmc.weights]
    if untracked:
        raise SpecError(f"{source}: field 'aggregate_joints': {untracked} are not tracked; tracked joints: "
                        f"{', '.join(trial.cmc.weights)}")
    return ranges


def load_study(path: Path | str) -> StudyPlan:
    """Read, expand and validate a study YAML: every case's trial is built and checked before anything runs.

    Parameters
    ----------
    path : Path or str
        Study YAML (``trial``, ``sweep``, ``pathology``, ``series``, ``time_limit_s``).

    Returns
    -------
    StudyPlan
        ``spec`` (the validated study), ``base_trial`` (the trial mapping before the sweep), ``cases``
        (id and swept values of each case) and ``trials`` (one validated ``TrialSpec`` per case).

    Raises
    ------
    SpecError
        Bad YAML (file + field), a swept path the trial lacks, a case whose trial is invalid.
    ModelError
        A case's model lacks a joint or actuator the spec names.

    Examples
    --------
    >>> from fingerexo_cli import load_study
    >>> plan = load_study("configs/smoke.yaml")
    >>> len(plan.cases)
    12
    """
    path = Path(path)
    spec = study_spec_from_dict(read_yaml(path), path)
    raw, raw_source = raw_trial(spec, path)
    base = with_overrides(spec, path, raw)
    apply_pathologies(base, [p.as_dict() for p in spec.pathology], str(path))   # fail before expanding
    cases = expand_cases(spec, base, source=str(path), root=path.parent)
    trials: list[TrialSpec] = []
    checked: dict = {}
    for k, case in enumerate(cases):
        source = f"{path} (case {k + 1} of {len(cases)}: {format_params(case.params) or 'base trial'})"
        try:
            trial = trial_from_dict(case.trial, source, path.parent)
            signature = _name_signature(case.trial)
            if signature not in checked:
                checked[signature] = check_trial_against_model(trial, source)
            else:                       # the same names: only the reference's reach is new
                check_reference_in_range(trial, checked[signature], source)
        except FingerexoError as exc:
            raise _locate_case_error(spec, path, raw, raw_source, base, exc) from None
        trials.append(trial)
    return StudyPlan(path=path, spec=spec, base_trial=base, cases=cases, trials=trials)


# --- specs built on a base trial (optimise, sensitivity) ---------------------------------------


def load_base(spec, path: Path) -> dict[str, Any]:
    """The base trial mapping of a spec with ``trial`` and ``overrides`` fields (as a study's), checked on
    its own and with the overrides: fields, model file, the names the model must have."""
    raw, raw_source = raw_trial(spec, path)
    check_base_trial(spec, path, raw, raw_source)
    base = with_overrides(spec, path, raw)
    check_trial(base, f"{path} (overrides)", path.parent)
    return base


def trial_with(base: dict[str, Any], params: dict[str, Any], path: Path, section: str) -> dict[str, Any]:
    trial = copy.deepcopy(base)
    for name, value in params.items():
        set_path(trial, name, value, f"{path}: field '{section}.{name}'")
    return trial


def check_corners(base: dict[str, Any], bounds: dict[str, tuple[float, float]], path: Path, section: str) -> None:
    """Every parameter at its low, then its high bound, must make a valid trial (all fields are boxes)."""
    for label, index in (("low", 0), ("high", 1)):
        params = {name: float(b[index]) for name, b in bounds.items()}
        source = f"{path} ({section} at their {label} bounds: {format_params(params)})"
        trial = trial_from_dict(trial_with(base, params, path, section), source, path.parent)
        if index == 0:
            ranges = check_trial_against_model(trial, source)
        else:
            check_reference_in_range(trial, ranges, source)


def metric_names(base: dict[str, Any], path: Path) -> set[str] | None:
    """The metric columns a trial of this model produces (a 0.02 s probe run); None if the probe failed."""
    probe = copy.deepcopy(base)
    probe.setdefault("trajectory", {})["duration_s"] = 0.02
    try:
        metrics = run_trial(trial_from_dict(probe, f"{path} (probe)", path.parent), source=f"{path} (probe)",
                            want_series=False).metrics
    except FingerexoError:
        raise
    except Exception:   # noqa: BLE001 - a numerical failure of the probe: the real runs will report it
        return None
    if metrics.get("status") == "error":
        return None
    return set(metrics) - set(NOT_METRICS) | {"case_wall_s"}


def check_metrics(names: list[tuple[str, str]], known: set[str] | None, path: Path) -> None:
    """``names``: (field, metric) pairs; each metric must be a column of a trial's metrics."""
    if known is None:
        return
    for where, metric in names:
        if metric not in known:
            close = sorted(k for k in known if k.split("_")[0] == metric.split("_")[0])[:6]
            hint = f" (e.g. {', '.join(close)})" if close else ""
            raise SpecError(f"{path}: field '{where}': unknown metric '{metric}'{hint}")
