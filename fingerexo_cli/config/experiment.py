"""Pydantic model of a virtual-experiment file (``configs/experiments/NAME.yaml``, Agarwal et al. 2016
§3.5): a healthy baseline trial and impaired variants (pathology edits and dotted overrides); see
:mod:`fingerexo_cli.workflows.experiments`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field, field_validator

from fingerexo_cli.config.base import Strict, read_yaml, validate_as
from fingerexo_cli.errors import SpecError

BASELINE = "healthy"
HYPOTHESES = {
    "i": "weak FDSI -> lower average muscle force and higher exotendon force",
    "ii": "2x joint stiffness -> higher muscle excitation and force",
    "iii": "flexor excitation >= 0.8 -> larger joint RMS error",
    "iv": "contracted FDSI -> higher FDSI force, most at the start and end of the motion",
    "v": "85 % vs 15 % recovery -> more active muscle force",
}


class Variant(Strict):
    pathology: list[dict[str, Any]] = Field(default_factory=list, description="pathology edits, in order")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted-key overrides of the variant's trial")


class ExperimentSpec(Strict):
    description: str = ""
    hypothesis: str = Field(description="which of the paper's hypotheses (i)-(v) the experiment tests")
    trial: str = Field(description="trial YAML of the healthy baseline (relative to this file)")
    variants: dict[str, Variant] = Field(min_length=1, description="impaired variants by name (not 'healthy': "
                                                                 "that is the baseline)")

    @field_validator("variants")
    @classmethod
    def _baseline_name_is_taken(cls, value):
        if BASELINE in value:
            raise ValueError(f"'{BASELINE}' is the baseline's name; give the variant another name")
        return value


# Variants a hypothesis compares by name (the others compare every variant against the healthy baseline).
NEEDED_VARIANTS = {"v": ("recovery_15", "recovery_85")}


def load_experiment(path: Path) -> ExperimentSpec:
    spec = validate_as(ExperimentSpec, read_yaml(path), path)
    if spec.hypothesis not in HYPOTHESES:
        raise SpecError(f"{path}: field 'hypothesis': must be one of {', '.join(HYPOTHESES)}, got {spec.hypothesis!r}")
    missing = [v for v in NEEDED_VARIANTS.get(spec.hypothesis, ()) if v not in spec.variants]
    if missing:
        raise SpecError(f"{path}: field 'variants': hypothesis {spec.hypothesis} compares "
                        f"{' and '.join(NEEDED_VARIANTS[spec.hypothesis])}; missing {', '.join(missing)}")
    return spec
