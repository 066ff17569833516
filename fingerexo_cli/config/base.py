"""The base of every spec: one strict pydantic base, YAML reading, dotted paths and ``--set`` overrides,
and the one-line description of a validation error (file, field, what is allowed).

Nothing here opens a model or a data file: checks against files and models are the planning step's
(:mod:`fingerexo_cli.batch.plan`)."""

from __future__ import annotations

import copy
import errno
import os
import re
import types
from pathlib import Path
from typing import Any, Union, get_args, get_origin

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator

from fingerexo_cli.errors import SpecError


def _is_number_type(annotation: Any) -> bool:
    """float, int, or an optional / union of them (``float | None``)."""
    if annotation in (float, int):
        return True
    if get_origin(annotation) in (Union, types.UnionType):
        args = [a for a in get_args(annotation) if a is not type(None)]
        return bool(args) and all(a in (float, int) for a in args)
    return False


class Strict(BaseModel):
    """The base of every spec model: unknown keys rejected, instances frozen, NaN and inf refused, and
    a number field given a string (``k1: "750"``) refused rather than coerced."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _numbers_are_not_strings(cls, value, info: ValidationInfo):
        if _is_number_type(cls.model_fields[info.field_name].annotation):
            if isinstance(value, bool):
                raise ValueError(f"must be a number, not the boolean {str(value).lower()}")
            if isinstance(value, str):
                raise ValueError(f"must be a number, not the string {value!r} (YAML 1.2: write the number "
                                 "unquoted, in decimal)")
        return value


# The YAML 1.2 core schema's scalars (https://yaml.org/spec/1.2.2/#1032-tag-resolution), replacing PyYAML's
# YAML 1.1 ones: 5:00 is a string (not sexagesimal 300), yes/no/on/off strings (not booleans), 7.5e2 a
# number. A decimal with a leading zero (0750: octal 488 in YAML 1.1, 750 in 1.2) is left a string, so a
# number field refuses it instead of guessing.
_BOOL_12 = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_INT_12 = re.compile(r"^(?:[-+]?(?:0|[1-9][0-9]*)|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT_12 = re.compile(r"^(?:[-+]?(?:\.[0-9]+|(?:0|[1-9][0-9]*)(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                       r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$")
_YAML11_TAGS = ("tag:yaml.org,2002:bool", "tag:yaml.org,2002:int", "tag:yaml.org,2002:float")


class _SpecLoader(yaml.SafeLoader):
    """Safe YAML read with the YAML 1.2 core schema, duplicate keys refused."""


_SpecLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag not in _YAML11_TAGS]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_SpecLoader.add_implicit_resolver("tag:yaml.org,2002:bool", _BOOL_12, list("tTfF"))
_SpecLoader.add_implicit_resolver("tag:yaml.org,2002:int", _INT_12, list("-+0123456789"))
_SpecLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def _int_12(loader: _SpecLoader, node: yaml.ScalarNode) -> int:
    text = loader.construct_scalar(node)
    if text.startswith("0o"):
        return int(text[2:], 8)
    if text.startswith("0x"):
        return int(text[2:], 16)
    return int(text, 10)


_SpecLoader.add_constructor("tag:yaml.org,2002:int", _int_12)


def _mapping_without_duplicates(loader: _SpecLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first on line {seen[key] + 1})", key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_SpecLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates)


def parse_yaml_value(text: str) -> Any:
    """A value as the spec files read it (``--set k1=7.5e2`` is 750.0)."""
    return yaml.load(text, Loader=_SpecLoader)  # noqa: S506 - a SafeLoader subclass


def missing(path: Path) -> str:
    """Why a path that does not exist as a file is not there: not found, or a symbolic link that loops
    or points at nothing (which ``exists()`` alone reports as not found)."""
    if not path.is_symlink():
        return "file not found"
    try:
        os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "a symbolic link loop (it leads back to itself), not a file"
    return f"a symbolic link to {os.readlink(path)}, which does not exist"


def read_yaml(path: Path) -> dict[str, Any]:
    """A spec file's top-level mapping. Missing, empty, binary, invalid YAML, duplicate keys and a
    top level that is not a mapping are one-line :class:`SpecError` s naming the file (and line)."""
    path = Path(path)
    if path.is_dir():
        raise SpecError(f"{path}: a folder, not a spec file")
    if not path.is_file():
        raise SpecError(f"{path}: not a regular file" if path.exists() else f"{path}: {missing(path)}")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise SpecError(f"{path}: not a text file (a YAML spec is UTF-8 text)") from None
    except OSError as exc:
        raise SpecError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if "\x00" in text:
        raise SpecError(f"{path}: not a text file (a YAML spec is UTF-8 text)")
    try:
        data = yaml.load(text, Loader=_SpecLoader)  # noqa: S506 - a SafeLoader subclass
    except RecursionError:
        raise SpecError(f"{path}: nested too deeply to be a spec") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise SpecError(f"{path}{where}: not valid YAML: {getattr(exc, 'problem', exc)}") from None
    if data is None:
        raise SpecError(f"{path}: the file is empty (a spec needs at least one key)")
    if not isinstance(data, dict):
        raise SpecError(f"{path}: top level must be a mapping of keys, got {type(data).__name__}")
    return data


def describe_validation_error(path: Path | str, exc: ValidationError) -> str:
    """One line: file, first failing field path, and what is allowed. An unknown key comes first: a
    misspelt required key is reported as the key the file has, not as the one it lacks."""
    errors = exc.errors()
    err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    field = ".".join(str(p) for p in err["loc"]) or "(top level)"
    if err["type"] == "extra_forbidden":
        parent_loc = err["loc"][:-1]
        return f"{path}: unknown key '{field}'" + (f" (in {'.'.join(map(str, parent_loc))})" if parent_loc else "")
    message = err["msg"]
    if message.startswith("Value error, "):
        message = message[len("Value error, "):]
    if not err["loc"] or isinstance(err.get("input"), (dict, list)):
        return f"{path}: field '{field}': {message}"         # the input is the whole (sub)mapping
    return f"{path}: field '{field}': {message} (got {err.get('input')!r})"


def parse_override(text: str) -> tuple[list[str], Any]:
    """``KEY=VALUE`` with a dotted key; the value is parsed as YAML (numbers, lists, strings)."""
    if "=" not in text:
        raise SpecError(f"--set {text!r}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise SpecError(f"--set {text!r}: empty key")
    if not raw.strip():
        raise SpecError(f"--set {text!r}: empty value (write KEY=VALUE; to keep the default, leave the key out)")
    try:
        value = parse_yaml_value(raw)
    except yaml.YAMLError:
        value = raw
    return key.split("."), value


def _model_class(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model an annotation names (``X`` or ``X | None``), else None."""
    for candidate in (annotation, *get_args(annotation)):
        if isinstance(candidate, type) and issubclass(candidate, BaseModel):
            return candidate
    return None


def default_mapping(schema: type[BaseModel] | None, keys: list[str]) -> dict[str, Any] | None:
    """The default value, as plain data, of the mapping field at dotted ``keys`` of ``schema`` (reached
    through nested models: ``cmc.weights`` of a trial), or None where ``keys`` is not such a field."""
    cls = schema
    for depth, key in enumerate(keys):
        field = cls.model_fields.get(key) if cls is not None else None
        if field is None:
            return None
        sub = _model_class(field.annotation)
        if sub is not None and depth < len(keys) - 1:
            cls = sub
            continue
        if depth == len(keys) - 1 and get_origin(field.annotation) is dict:
            default = field.get_default(call_default_factory=True) or {}
            return {k: v.model_dump() if isinstance(v, BaseModel) else copy.deepcopy(v) for k, v in default.items()}
        return None
    return None


def apply_overrides(data: dict[str, Any], overrides: list[str],
                    schema: type[BaseModel] | None = None) -> dict[str, Any]:
    """``KEY=VALUE`` edits (dotted keys) of a spec mapping, on a copy. With ``schema`` (the spec's
    model), an edit inside a mapping the file left at its default edits one key of the default
    (``cmc.weights.mcp=500`` keeps the other joints' weights) instead of replacing the mapping."""
    data = copy.deepcopy(data)
    for text in overrides:
        keys, value = parse_override(text)
        node = data
        for depth, key in enumerate(keys[:-1]):
            child = node.get(key)
            if child is None:
                default = default_mapping(schema, keys[:depth + 1])
                child = node[key] = default if default is not None else {}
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


def set_path(data: dict[str, Any], dotted: str, value: Any, field: str) -> None:
    """Set ``data[a][b][c] = value`` for ``dotted = "a.b.c"``, creating mappings on the way; a
    numeric part indexes an existing list (``excitation_bounds.FDSI.1``)."""
    keys = dotted.split(".")
    node: Any = data
    for depth, key in enumerate(keys):
        last = depth == len(keys) - 1
        where = ".".join(keys[:depth]) or "(top level)"
        if isinstance(node, list):
            if not key.isdigit() or int(key) >= len(node):
                raise SpecError(f"{field}: '{where}' is a list of {len(node)}; '{key}' is not an index into it")
            index: Any = int(key)
        elif isinstance(node, dict):
            index = key
            if not last and node.get(key) is None:
                node[key] = {}
        else:
            raise SpecError(f"{field}: '{where}' is not a mapping (it is {node!r})")
        if last:
            node[index] = value
        else:
            node = node[index]


def check_dotted_paths(names, field: str) -> None:
    """Every name a dotted trial path (``k3``, ``muscles.FDSI.f0_scale``): no empty part."""
    for name in names:
        if not name or any(not part for part in name.split(".")):
            raise ValueError(f"{field}: '{name}' is not a dotted trial path")


def load_yaml_as(model_cls: type[BaseModel], path: Path):
    """Read ``path`` and validate it as ``model_cls``; errors as :class:`SpecError` naming file and field."""
    return validate_as(model_cls, read_yaml(path), path)
