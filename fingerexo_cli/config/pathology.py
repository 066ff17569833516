"""Pathology edits (Agarwal et al. 2016 §3.5): small named functions of a trial's model and CMC bounds.

Each edit takes the trial as a plain mapping (the YAML's structure) and returns a new one; the edits
only set fields of :class:`fingerexo_cli.config.trial.TrialSpec`, so every edit is validated like any
spec. An edit that bounds an excitation lists the actuators whose bounds it set (``bounded``), so a
study can report the fraction of time those bounds were active (a bound never active is a no-op).

| name | paper | what it sets |
|---|---|---|
| ``weak_muscle_strength`` | muscle dystrophy: FDSI F0 x 0.5 | ``muscles.<m>.f0_scale`` |
| ``weak_muscle_excitation`` | limited neural excitation: u_FDSI <= 0.05 | ``excitation_bounds.<m>`` max |
| ``hypertonicity`` | 2x passive stiffness of the finger joints | ``joints.<j>.stiffness_scale`` |
| ``imbalance`` | flexors 0.8 <= u <= 1 | ``excitation_bounds.<m>`` min/max |
| ``contracture`` | FDSI optimal fibre length x 0.9, slack length fixed | ``muscles.<m>.l_opt_scale`` |
| ``recovery`` | finger muscles u <= 0.15 / 0.85 | ``excitation_bounds.<m>`` max |
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass
from typing import Any, Callable

from fingerexo_cli.errors import SpecError
from fingerexo_cli.names import FINGER_JOINTS, FLEXORS, MUSCLES


@dataclass(frozen=True)
class EditResult:
    trial: dict[str, Any]
    bounded: tuple[str, ...] = ()


def _edit(fn: Callable[..., EditResult]) -> Callable[..., EditResult]:
    """An edit works on a deep copy: the caller's trial mapping is never changed."""
    @functools.wraps(fn)
    def on_a_copy(trial: dict, *args, **kwargs) -> EditResult:
        return fn(copy.deepcopy(trial), *args, **kwargs)
    return on_a_copy


def _muscle_field(trial: dict, muscle: str, key: str, factor: float) -> None:
    entry = trial.setdefault("muscles", {}).setdefault(muscle, {})
    entry[key] = float(entry.get(key, 1.0)) * float(factor)


class OutOfRange(ValueError):
    """A pathology parameter outside what it can mean (refused, never clipped)."""

    def __init__(self, parameter: str, value: float, allowed: str):
        super().__init__(f"{value!r} is outside {allowed}")
        self.parameter = parameter


def _excitation(parameter: str, value: float) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise OutOfRange(parameter, value, "[0, 1] (a share of full excitation)")
    return value


def _factor(value: float) -> float:
    value = float(value)
    if not value > 0.0:
        raise OutOfRange("factor", value, "(0, inf) (a scale of the nominal value)")
    return value


def _bound(trial: dict, actuator: str, hi: float, lo: float = 0.0) -> None:
    """Narrow the actuator's excitation bounds to [lo, hi] (an edit never widens them)."""
    bounds = trial.setdefault("excitation_bounds", {})
    old_lo, old_hi = bounds.get(actuator, (0.0, 1.0))
    bounds[actuator] = [max(float(old_lo), float(lo)), min(float(old_hi), float(hi))]


@_edit
def weak_muscle_strength(trial: dict, muscle: str = "FDSI", factor: float = 0.5) -> EditResult:
    _muscle_field(trial, muscle, "f0_scale", _factor(factor))
    return EditResult(trial)


@_edit
def weak_muscle_excitation(trial: dict, muscle: str = "FDSI", max: float = 0.05) -> EditResult:  # noqa: A002
    _bound(trial, muscle, hi=_excitation("max", max))
    return EditResult(trial, (muscle,))


@_edit
def hypertonicity(trial: dict, factor: float = 2.0, joints: tuple[str, ...] = FINGER_JOINTS) -> EditResult:
    for joint in joints:
        entry = trial.setdefault("joints", {}).setdefault(joint, {})
        entry["stiffness_scale"] = float(entry.get("stiffness_scale", 1.0)) * _factor(factor)
    return EditResult(trial)


@_edit
def imbalance(trial: dict, min: float = 0.8, max: float = 1.0,  # noqa: A002
              muscles: tuple[str, ...] = FLEXORS) -> EditResult:
    lo, hi = _excitation("min", min), _excitation("max", max)
    if lo > hi:
        raise OutOfRange("min", lo, f"[0, max = {hi:g}]")
    for muscle in muscles:
        _bound(trial, muscle, lo=lo, hi=hi)
    return EditResult(trial, tuple(muscles))


@_edit
def contracture(trial: dict, muscle: str = "FDSI", factor: float = 0.9) -> EditResult:
    _muscle_field(trial, muscle, "l_opt_scale", _factor(factor))
    return EditResult(trial)


@_edit
def recovery(trial: dict, level: float = 0.85, muscles: tuple[str, ...] = MUSCLES) -> EditResult:
    level = _excitation("level", level)
    for muscle in muscles:
        _bound(trial, muscle, hi=level)
    return EditResult(trial, tuple(muscles))


PATHOLOGIES: dict[str, Callable[..., EditResult]] = {
    "weak_muscle_strength": weak_muscle_strength,
    "weak_muscle_excitation": weak_muscle_excitation,
    "hypertonicity": hypertonicity,
    "imbalance": imbalance,
    "contracture": contracture,
    "recovery": recovery,
}


def apply_pathologies(trial: dict[str, Any], edits: list[dict[str, Any]], source: str = "spec") -> EditResult:
    """Apply ``edits`` (each ``{name: ..., <parameter>: value}``) in order to a copy of ``trial``."""
    trial = copy.deepcopy(trial)
    bounded: list[str] = []
    for k, edit in enumerate(edits):
        edit = dict(edit)
        name = edit.pop("name", None)
        if name not in PATHOLOGIES:
            raise SpecError(f"{source}: field 'pathology.{k}.name': unknown pathology {name!r} "
                            f"(allowed: {', '.join(PATHOLOGIES)})")
        try:
            result = PATHOLOGIES[name](trial, **edit)
        except TypeError as exc:
            raise SpecError(f"{source}: field 'pathology.{k}': {name}: {exc}") from None
        except OutOfRange as exc:
            raise SpecError(f"{source}: field 'pathology.{k}.{exc.parameter}': {name}: {exc}") from None
        except ValueError:
            numbers = ", ".join(f"{key}={value!r}" for key, value in edit.items())
            raise SpecError(f"{source}: field 'pathology.{k}': {name}: its parameters must be numbers "
                            f"(got {numbers})") from None
        trial = result.trial
        bounded += [b for b in result.bounded if b not in bounded]
    return EditResult(trial, tuple(bounded))
