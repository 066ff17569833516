"""YAML -> validated spec. Errors name the file and the field path."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from fingerexo_cli.errors import SpecError
from fingerexo_cli.spec.schema import TrialSpec


def read_yaml(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"{path}: file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise SpecError(f"{path}{where}: not valid YAML: {getattr(exc, 'problem', exc)}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise SpecError(f"{path}: top level must be a mapping of keys, got {type(data).__name__}")
    return data


def describe_validation_error(path: Path | str, exc: ValidationError) -> str:
    """One line: file, first failing field path, and what is allowed."""
    err = exc.errors()[0]
    field = ".".join(str(p) for p in err["loc"]) or "(top level)"
    if err["type"] == "extra_forbidden":
        parent_loc = err["loc"][:-1]
        return f"{path}: unknown key '{field}'" + (f" (in {'.'.join(map(str, parent_loc))})" if parent_loc else "")
    message = err["msg"]
    if message.startswith("Value error, "):
        message = message[len("Value error, "):]
    return f"{path}: field '{field}': {message} (got {err.get('input')!r})"


def parse_override(text: str) -> tuple[list[str], Any]:
    """``KEY=VALUE`` with a dotted key; the value is parsed as YAML (numbers, lists, strings)."""
    if "=" not in text:
        raise SpecError(f"--set {text!r}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise SpecError(f"--set {text!r}: empty key")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    data = copy.deepcopy(data)
    for text in overrides:
        keys, value = parse_override(text)
        node = data
        for key in keys[:-1]:
            child = node.get(key)
            if child is None:
                child = node[key] = {}
            if not isinstance(child, dict):
                raise SpecError(f"--set {text!r}: '{key}' is not a mapping")
            node = child
        node[keys[-1]] = value
    return data


def _resolve(value: str, folder: Path) -> str:
    candidate = Path(value).expanduser()
    return str(candidate if candidate.is_absolute() else (folder / candidate).resolve())


def resolve_paths(data: dict[str, Any], folder: Path, keys: tuple[str, ...] = ("model",)) -> dict[str, Any]:
    """Relative paths -> absolute, relative to ``folder``: the top-level ``keys`` and ``trajectory.file``."""
    data = dict(data)
    for key in keys:
        if isinstance(data.get(key), str):
            data[key] = _resolve(data[key], folder)
    trajectory = data.get("trajectory")
    if isinstance(trajectory, dict) and isinstance(trajectory.get("file"), str):
        data["trajectory"] = {**trajectory, "file": _resolve(trajectory["file"], folder)}
    return data


def validate_as(model_cls: type[BaseModel], data: dict[str, Any], source: Path | str):
    try:
        return model_cls.model_validate(data)
    except ValidationError as exc:
        raise SpecError(describe_validation_error(source, exc)) from None


def trial_from_dict(data: dict[str, Any], source: Path | str, folder: Path) -> TrialSpec:
    spec = validate_as(TrialSpec, resolve_paths(data, folder), source)
    if not spec.model.is_file():
        raise SpecError(f"{source}: field 'model': model file not found: {spec.model}")
    if spec.trajectory.file:
        from fingerexo_cli.opensim_io import check_motion_file

        check_motion_file(spec.trajectory, spec.model, source)
    return spec


def load_trial(path: Path, overrides: list[str] | None = None) -> TrialSpec:
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides or [])
    return trial_from_dict(data, path, path.parent)


def read_trial_dict(path: Path, overrides: list[str] | None = None) -> dict[str, Any]:
    """A trial YAML as a mapping with relative paths resolved (for studies that edit it before
    validation); validate it with :func:`trial_from_dict`."""
    path = Path(path)
    return resolve_paths(apply_overrides(read_yaml(path), overrides or []), path.parent)
