"""Generate the docs' reference pages at build time (mkdocs-gen-files): the YAML fields of every spec,
read from the pydantic models the loaders validate with, and the Python API page, one entry per name of
``fingerexo_cli.__all__``. Nothing here is typed by hand, so the pages cannot drift from the code."""

from __future__ import annotations

import enum
import typing

import mkdocs_gen_files
from pydantic import BaseModel
from pydantic_core import PydanticUndefined

import fingerexo_cli
from fingerexo_cli.config.experiment import ExperimentSpec
from fingerexo_cli.config.fit import FitConfig
from fingerexo_cli.config.optimise import OptimizeSpec
from fingerexo_cli.config.sensitivity import SensitivitySpec
from fingerexo_cli.config.study import StudySpec
from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.workflows.ensemble import EnsembleSpec

SPECS = [
    (TrialSpec, "trial YAML", "`fingerexo run`, and the `trial:` of every other file"),
    (StudySpec, "study YAML", "`fingerexo sweep`, `fingerexo reproduce --study`"),
    (ExperimentSpec, "experiment YAML", "`fingerexo experiment` (`configs/experiments/`)"),
    (OptimizeSpec, "optimisation / calibration YAML", "`fingerexo optimize`, `fingerexo calibrate`"),
    (EnsembleSpec, "ensemble YAML", "`fingerexo ensemble`"),
    (SensitivitySpec, "sensitivity YAML", "`fingerexo sensitivity`"),
    (FitConfig, "moment-arm fit YAML", "`fingerexo fit-moment-arms`"),
]


def _models_in(annotation) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def _type_name(annotation) -> str:
    if isinstance(annotation, type):
        if issubclass(annotation, BaseModel):
            return f"[{annotation.__name__}](#{annotation.__name__.lower()})"
        if issubclass(annotation, enum.Enum):
            return " \\| ".join(repr(m.value) for m in annotation)
        return annotation.__name__
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Literal:
        return " \\| ".join(repr(a) for a in args)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        return " \\| ".join(_type_name(a) for a in args)
    if origin is not None:
        inner = ", ".join(_type_name(a) for a in args)
        return f"{getattr(origin, '__name__', str(origin))}[{inner}]"
    return str(annotation).replace("|", "\\|")


def _default(field) -> str:
    if field.default_factory is not None:
        try:
            value = field.default_factory()
        except TypeError:
            return "(computed)"
        if isinstance(value, BaseModel):
            return "(all defaults)"
        return f"`{value!r}`" if len(repr(value)) < 60 else "(see description)"
    if field.default is PydanticUndefined:
        return "**required**"
    return f"`{field.default!r}`"


def _bounds(field) -> str:
    words = {"gt": ">", "ge": "≥", "lt": "<", "le": "≤"}
    parts = []
    for item in field.metadata:
        for attr, sign in words.items():
            value = getattr(item, attr, None)
            if value is not None:
                parts.append(f"{sign} {value:g}")
    return ", ".join(parts)


def _model_table(model: type[BaseModel]) -> str:
    doc = (model.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
    lines = [f"### {model.__name__}", "", doc, "", "| field | type | default | bounds | meaning |", "|---|---|---|---|---|"]
    for name, field in model.model_fields.items():
        key = field.alias or name
        description = (field.description or "").replace("|", "\\|").replace("\n", " ")
        lines.append(f"| `{key}` | {_type_name(field.annotation)} | {_default(field)} | {_bounds(field)} | {description} |")
    return "\n".join(lines) + "\n"


def yaml_fields_page() -> str:
    out = ["# YAML fields (generated)", "",
           "Every field each YAML file accepts, generated from the pydantic models its loader validates with "
           "(`docs/gen_reference.py`). Unknown keys are refused. `fingerexo schema --kind trial|study` prints the "
           "same as JSON Schema.", ""]
    seen: set[type[BaseModel]] = set()
    for spec, title, used_by in SPECS:
        out += [f"## {title}", "", f"Read by {used_by}: [{spec.__name__}](#{spec.__name__.lower()}).", ""]
    out += ["## Models", ""]
    queue = [spec for spec, _, _ in SPECS]
    while queue:
        model = queue.pop(0)
        if model in seen:
            continue
        seen.add(model)
        out.append(_model_table(model))
        for field in model.model_fields.values():
            queue += [m for m in _models_in(field.annotation) if m not in seen]
    return "\n".join(out)


def api_page() -> str:
    out = ["# Python API", "",
           "Every command is a thin layer over one of these functions, importable from the package root "
           "(`from fingerexo_cli import run_trial`); each is loaded on first use. Generated from the docstrings "
           "(`docs/gen_reference.py`).", ""]
    for name in fingerexo_cli.__all__:
        out += [f"::: {fingerexo_cli.API[name]}.{name}", ""]
    return "\n".join(out)


with mkdocs_gen_files.open("reference/yaml-fields.md", "w") as page:
    page.write(yaml_fields_page())
with mkdocs_gen_files.open("reference/api.md", "w") as page:
    page.write(api_page())
