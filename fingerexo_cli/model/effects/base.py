"""What every candidate effect is: its parameters, where it can act, how it is screened and what curve
sums it up (:class:`Effect`), and what it reads from the screening of the measured trials
(:class:`ScreenInputs`, the seam between this layer and the discrepancy workflow).

Sign conventions: joint angles flexion positive; a generalised force tau_eff adds to the equations of
motion M qdd + c = tau_known + tau_eff. For screening, :meth:`Effect.regressors` gives tau_eff as a
linear function of the parameters (at fixed shape parameters), so the effect can be fitted to the
inverse-dynamics residual by linear least squares.

A second functional form of an effect is a subclass of that effect (its family): ``screened = False``,
and :meth:`Effect.family_name` is the nearest screened class it derives from.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from fingerexo_cli.model.effects.plan import Plan, build_plan
from fingerexo_cli.model.index import named

FRICTION_SMOOTHING_RAD_S = 0.05     # tanh(v / v0) stands for sign(v) in the screening regressors
TENDON_SMOOTHING_M_S = 0.002
MIN_SPEED_RAD_S = 0.01              # power-law damping: |v| is floored here (n < 1 diverges at rest)


@dataclass(frozen=True)
class Param:
    name: str
    unit: str
    lo: float
    hi: float
    typical: float        # a physically typical magnitude: scale for the fits and the finite differences
    shape: bool = False   # nonlinear ("shape") parameter: gridded in screening, fitted in refinement


@runtime_checkable
class ScreenInputs(Protocol):
    """What an effect reads from the screening of the measured trials (the seam between this layer and
    the discrepancy workflow, whose ``ScreenContext`` provides it): the model, its exotendons, the
    trials' states and measured tensions, the inverse-dynamics residual, and the derivatives screening
    computes on request."""

    model: mujoco.MjModel
    exotendons: list[str]
    qpos: np.ndarray            # (samples, nq)
    qvel: np.ndarray            # (samples, nv)
    qacc: np.ndarray            # (samples, nv)
    tension: np.ndarray         # (samples, n_exo), measured
    tendon_jac: np.ndarray      # (samples, n_exo, nv)
    residual: np.ndarray        # (samples, nv)

    def angle_sensitivity(self, joint: str) -> np.ndarray: ...
    def mass_regressor(self, body: str) -> np.ndarray: ...
    def force_change(self, edited: mujoco.MjModel) -> np.ndarray: ...
    def muscle_passive(self, muscle: str) -> np.ndarray: ...


class Effect(ABC):
    name = "effect"
    kind = "joint"            # joint | exo_joint | exotendon | body | muscle | channel
    description = ""
    params: tuple[Param, ...] = ()
    screened = True           # False: a second functional form, tried against its family's screened form
    nested_start: dict[str, float] = {}   # a form's parameters where it is its family's screened form (its fit's start)
    reduces_to: dict[str, float] = {}     # the same, where it is no fit start: the form's base values
    mjcf = True               # fully expressible as an MJCF edit
    tau_by_edit = False       # True: tau is the inverse-dynamics force of the edited model (no regressors)

    @classmethod
    def family_name(cls) -> str:
        """The effect this form belongs to: the nearest screened class it derives from (itself when it is
        screened)."""
        for klass in cls.__mro__:
            if "name" in klass.__dict__ and klass.screened:
                return klass.name
        return cls.name

    @classmethod
    def base_values(cls) -> dict[str, float]:
        """The parameter values at which this form is its family's screened form (empty for that form)."""
        return cls.reduces_to or cls.nested_start

    # --- where it can be -------------------------------------------------------------------------
    def locations(self, model: mujoco.MjModel, exotendons: list[str]) -> list[str]:
        joints = named(model).joint_names
        if self.kind == "joint":
            return [j for j in joints if not j.startswith("exo_")]
        if self.kind == "exo_joint":
            return [j for j in joints if j.startswith("exo_")]
        if self.kind == "channel":
            return joints
        if self.kind == "exotendon":
            return list(exotendons)
        if self.kind == "muscle":
            return [model.actuator(i).name for i in range(model.nu)
                    if model.actuator(i).name not in exotendons and model.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_MUSCLE]
        if self.kind == "body":
            return [model.body(i).name for i in range(1, model.nbody)
                    if model.body_jntnum[i] > 0 and model.body_mass[i] > 0]
        raise ValueError(self.kind)

    # --- how it acts ----------------------------------------------------------------------------
    @abstractmethod
    def install(self, plan: Plan, location: str, p: dict[str, float]) -> None:
        """Add this effect at ``location`` with parameters ``p`` to ``plan`` (edits ``plan.model``)."""

    # --- screening ------------------------------------------------------------------------------
    def shape_grid(self) -> list[dict[str, float]]:
        """Values of the shape parameters tried in screening (one empty dict when there are none)."""
        return [{}]

    def regressors(self, ctx: ScreenInputs, location: str, shape: dict[str, float]) -> np.ndarray | None:
        """tau_eff per linear parameter: (n_linear, n_samples, nv), from the screening context."""
        return None

    def offset(self, ctx: ScreenInputs, location: str, shape: dict[str, float]) -> np.ndarray | None:
        """A part of tau_eff that does not scale with the linear parameters (n_samples, nv)."""
        return None

    def tau(self, ctx: ScreenInputs, location: str, p: dict[str, float]) -> np.ndarray:
        """tau_eff (n_samples, nv) at parameters ``p``: the regressors times the linear parameters, plus
        the offset (what a named effect takes off the inverse-dynamics residual); for an effect that is
        an edit of the model (``tau_by_edit``), the nominal F less the edited model's F."""
        if self.tau_by_edit:
            return ctx.force_change(build_plan(ctx.model, ctx.exotendons, [(self, location, p)]).model)
        shape = {q.name: p[q.name] for q in self.params if q.shape}
        phi = self.regressors(ctx, location, shape)
        off = self.offset(ctx, location, shape)
        out = np.zeros_like(ctx.residual)
        if phi is not None and phi.shape[0]:
            out += np.tensordot(np.array([p[q.name] for q in self.params if not q.shape]), phi, axes=1)
        if off is not None:
            out += off
        return out

    # --- what the effect is, as a curve -----------------------------------------------------------
    @abstractmethod
    def curve(self, p: dict[str, float], grid: np.ndarray, model: mujoco.MjModel, location: str) -> np.ndarray:
        """The effect's characteristic curve (torque-angle, torque-velocity, force-tension ...) on ``grid``."""

    @abstractmethod
    def curve_axis(self, visited: dict[str, np.ndarray], location: str) -> np.ndarray:
        """The grid over the visited range on which :meth:`curve` is compared (from ``visited`` series)."""

    # --- helpers ----------------------------------------------------------------------------------
    def linear_names(self) -> list[str]:
        return [q.name for q in self.params if not q.shape]

    def defaults(self) -> dict[str, float]:
        return {q.name: q.typical for q in self.params}


class EditedForm:
    """Mixin of a second form that acts as an edit of the model (``tau_by_edit``): it has no linear
    regressors of its own (it does not inherit its family's)."""
    tau_by_edit = True

    def regressors(self, ctx: ScreenInputs, location: str, shape: dict[str, float]) -> np.ndarray | None:
        return None

    def offset(self, ctx: ScreenInputs, location: str, shape: dict[str, float]) -> np.ndarray | None:
        return None


class ConstantEffect(Effect):
    """An effect summed up by one parameter (an offset, or a scale whose excess over 1 is compared)."""
    curve_param = ""
    curve_minus = 0.0

    def curve(self, p, grid, model, location):
        return np.full_like(grid, p[self.curve_param] - self.curve_minus)

    def curve_axis(self, visited, location):
        return np.zeros(1)


def dof_of(model: mujoco.MjModel, joint: str) -> int:
    return int(named(model).dof(joint))


def qadr_of(model: mujoco.MjModel, joint: str) -> int:
    return int(named(model).qpos(joint))


def span_of(x: np.ndarray, n: int = 41) -> np.ndarray:
    """``n`` points over the 1st-99th percentile of ``x`` (a curve's comparison grid)."""
    lo, hi = np.percentile(x, [1, 99])
    return np.linspace(lo, hi, n)


def joint_column(model: mujoco.MjModel, location: str, values: np.ndarray) -> np.ndarray:
    """One regressor (1, samples, nv) that is ``values`` on the joint's dof and 0 elsewhere."""
    out = np.zeros((1, len(values), model.nv))
    out[0, :, dof_of(model, location)] = values
    return out
