"""Pydantic models of an optimisation file (``fingerexo optimize OPT.yaml``) and of the base-trial part
that sensitivity files share; see :mod:`fingerexo_cli.workflows.optimise` for the file's layout."""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, model_validator

from fingerexo_cli.config.base import Strict, check_dotted_paths

MAX_EVALUATIONS = 100_000


def metric_number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")



class Variable(Strict):
    """Search interval of one dotted trial field, in that field's unit (k1-k4: N/m; misalignment_mm: mm)."""

    low: float = Field(description="lower bound (the field's unit)")
    high: float = Field(description="upper bound, > low")
    step: float | None = Field(None, description="grid step from low (optional; default continuous)", gt=0)
    log: bool = Field(False, description="sample on a log scale (low > 0; not with step)")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.high > self.low:
            raise ValueError(f"high ({self.high:g}) must be > low ({self.low:g})")
        if self.log and (self.low <= 0 or self.step is not None):
            raise ValueError("log needs low > 0 and no step")
        return self


class Target(Strict):
    """A metric's target value: the term weight * ((metric - value) / value)^2 (squared relative error)."""

    value: float = Field(description="target value (the metric's unit), not 0")
    weight: float = Field(1.0, description="weight of the squared relative error", ge=0)

    @model_validator(mode="after")
    def _nonzero(self):
        if self.value == 0 or not math.isfinite(self.value):
            raise ValueError(f"value must be finite and not 0, got {self.value}")
        return self


class Prior(Strict):
    """A variable's prior: the term ((x - mean) / sd)^2, so that a value the targets do not identify stays
    near its prior instead of drifting to a bound."""

    mean: float = Field(description="the prior's centre (the variable's unit)")
    sd: float = Field(description="the prior's spread, > 0", gt=0)
    source: str = Field(min_length=1, description="where centre and spread come from (author, year, or the "
                                                  "physical bound they are read from)")


class Objective(Strict):
    """Weighted sum of metric columns (``finger_angle_error_deg``, ``joint_reaction_N``, ``mean_force_N_TE``...)
    plus weighted squared relative errors to target values (calibration), plus the variables' priors."""

    terms: dict[str, float] = Field(default_factory=dict, description="metric column -> weight")
    targets: dict[str, Target] = Field(default_factory=dict,
                                       description="metric column -> {value, weight}: weight ((m - value)/value)^2")
    priors: dict[str, Prior] = Field(default_factory=dict,
                                     description="variable -> {mean, sd, source}: ((x - mean)/sd)^2 added")
    direction: Literal["minimize", "maximize"] = Field("minimize", description="minimize or maximize the sum")

    @model_validator(mode="after")
    def _some_term(self):
        if not self.terms and not self.targets:
            raise ValueError("an objective needs terms or targets")
        if self.targets and self.direction != "minimize":
            raise ValueError("targets are squared errors: direction must be minimize")
        return self

    def value(self, metrics: dict, params: dict | None = None) -> float:
        total = sum(w * metric_number(metrics.get(m)) for m, w in self.terms.items())
        for m, t in self.targets.items():
            total += t.weight * ((metric_number(metrics.get(m)) - t.value) / t.value) ** 2
        return total + self.prior_value(params or {})

    def prior_value(self, params: dict) -> float:
        """sum over the priors of ((x - mean) / sd)^2 at the variables' values ``params``."""
        return float(sum(((metric_number(params.get(name)) - p.mean) / p.sd) ** 2 for name, p in self.priors.items()))


class Constraint(Strict):
    """``min <= metric <= max`` (either bound may be left out)."""

    metric: str = Field(description="metric column, e.g. reserve_ratio")
    min: float | None = Field(None, description="lower limit (the metric's unit)")
    max: float | None = Field(None, description="upper limit (the metric's unit)")

    @model_validator(mode="after")
    def _some_bound(self):
        if self.min is None and self.max is None:
            raise ValueError("a constraint needs min or max")
        if self.min is not None and self.max is not None and self.max < self.min:
            raise ValueError(f"max ({self.max:g}) must be >= min ({self.min:g})")
        return self


class TrialBasedSpec(Strict):
    """Fields shared by optimisation and sensitivity files: the base trial and its edits."""

    description: str | None = Field(None, description="free text")
    trial: str | dict[str, Any] = Field(description="trial YAML path (relative to this file's folder) or an "
                                                    "inline mapping of trial fields")
    overrides: list[str] = Field(default_factory=list, description="KEY=VALUE edits of the base trial")


class OptimizeSpec(TrialBasedSpec):
    """A design optimisation: base trial, variables with bounds, objective, constraints, budget."""

    variables: dict[str, Variable] = Field(min_length=1, description="dotted trial path -> {low, high[, step, log]}")
    objective: Objective
    constraints: list[Constraint] = Field(default_factory=list, description="limits on metric columns")
    require_ok: bool = Field(True, description="a candidate whose status is not 'ok' is infeasible")
    penalty: float = Field(1e6, description="score of an infeasible candidate (plus its total violation); "
                                            "must exceed every feasible objective")
    n_trials: int = Field(description="number of evaluations", ge=1, le=MAX_EVALUATIONS)
    seed: int = Field(0, description="seed of the sampler", ge=0)
    sampler: Literal["tpe", "random", "cmaes"] = Field(
        "tpe", description="tpe (Optuna TPE), random, or cmaes (CMA-ES, Hansen 2016, started at the priors' "
                           "centres where the objective has priors, else at the box's centre)")
    n_startup_trials: int = Field(10, description="random evaluations before TPE models the results", ge=1)
    initial_design: Literal["random", "corners"] = Field(
        "random", description="corners: evaluate the box's 2^d corners and its centre first (d <= 8), then the "
                              "sampler (designs are often best on a bound)")
    refine_fraction: float = Field(0.0, description="share of n_trials spent on a compass search around the "
                                                    "best design after the sampler (0: none)", ge=0, lt=1)
    refine_step: float = Field(0.1, description="first compass step, as a fraction of each variable's range; "
                                                "halved after a round without improvement", gt=0, le=0.5)
    time_limit_s: float = Field(60.0, description="per-evaluation wall-clock limit, s", gt=0, le=86400)

    @model_validator(mode="after")
    def _paths(self):
        check_dotted_paths(self.variables, "variables")
        for name in self.objective.priors:
            if name not in self.variables:
                raise ValueError(f"objective.priors: {name!r} is not a variable (variables: "
                                 f"{', '.join(self.variables)})")
        if self.objective.priors and self.objective.direction != "minimize":
            raise ValueError("objective.priors are squared deviations: direction must be minimize")
        return self
