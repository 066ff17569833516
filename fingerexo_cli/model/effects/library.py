"""The library of candidate effects a model may lack (paper §5.3 and the everyday ones of real rigs),
by name, with their families, and what names them on the command line and in files
(:class:`EffectInstance`): one effect at one location with its parameters."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from fingerexo_cli.errors import SpecError
from fingerexo_cli.model.effects.base import Effect
from fingerexo_cli.model.effects.body import SegmentMass, SegmentMassCom
from fingerexo_cli.model.effects.cable import CableSlack, CableSlackSmooth, TendonFriction, TendonFrictionCapstan
from fingerexo_cli.model.effects.joint import (
    ActuatorInertia, CoulombFriction, CoulombFrictionStribeck, InterfaceCompliance, InterfaceComplianceDeadband,
    JointDamping, JointOffset, NonlinearPassiveStiffness, NonlinearPassiveStiffnessCubic)
from fingerexo_cli.model.effects.muscle import PassiveMuscleScale, PassiveMuscleShift
from fingerexo_cli.model.effects.plan import Plan, build_plan
from fingerexo_cli.model.effects.sensor import SensorOffset, SensorOffsetGain

LIBRARY: dict[str, Effect] = {e.name: e for e in (
    NonlinearPassiveStiffness(), NonlinearPassiveStiffnessCubic(), JointDamping(), CoulombFriction(),
    CoulombFrictionStribeck(),
    TendonFriction(), TendonFrictionCapstan(),
    ActuatorInertia(), InterfaceCompliance(), InterfaceComplianceDeadband(), JointOffset(), SegmentMass(),
    SegmentMassCom(), SensorOffset(), SensorOffsetGain(), CableSlack(), CableSlackSmooth(),
    PassiveMuscleScale(), PassiveMuscleShift())}


def family_of(name: str) -> str:
    """The effect an effect's form belongs to (``tendon_friction_capstan`` -> ``tendon_friction``)."""
    return LIBRARY[name].family_name()


def forms_of(name: str) -> list[str]:
    """Every form in the library of the effect ``name`` is a form of (itself included)."""
    family = family_of(name)
    return [n for n in LIBRARY if family_of(n) == family]


@dataclass
class EffectInstance:
    name: str
    location: str
    parameters: dict[str, float]

    @property
    def effect(self) -> Effect:
        return LIBRARY[self.name]

    def as_dict(self) -> dict:
        return {"name": self.name, "location": self.location, "parameters": dict(self.parameters)}


def make_plan(model: mujoco.MjModel, exotendons: list[str], effects: list[EffectInstance]) -> Plan:
    """A copy of ``model`` with ``effects`` installed (the nominal model is not touched; parameters not
    given take their typical values)."""
    return build_plan(model, exotendons, [(inst.effect, inst.location, inst.effect.defaults() | inst.parameters)
                                          for inst in effects])


def curve_of(inst: EffectInstance, model: mujoco.MjModel, visited: dict[str, np.ndarray]) -> np.ndarray:
    """The instance's characteristic curve over the visited range (see :meth:`Effect.curve`)."""
    effect = inst.effect
    p = effect.defaults() | inst.parameters
    return effect.curve(p, effect.curve_axis(visited, inst.location), model, inst.location)


def parse_effects(names: list[str], locations: list[str], params: list[str], model: mujoco.MjModel,
                  exotendons: list[str], source: str = "--effect") -> list[EffectInstance]:
    """Effects from command-line lists: one location per name; ``KEY=VALUE`` or ``EFFECT.KEY=VALUE``
    parameters (unset ones take their typical value). Bad input is a one-line SpecError."""

    if len(locations) != len(names):
        raise SpecError(f"{source}: give one --location per --effect ({len(names)} effects, {len(locations)} locations)")
    out = []
    for name, location in zip(names, locations):
        if name not in LIBRARY:
            raise SpecError(f"{source}: unknown effect '{name}' (allowed: {', '.join(LIBRARY)})")
        allowed = LIBRARY[name].locations(model, exotendons)
        if location not in allowed:
            raise SpecError(f"--location: '{location}' is not a location of {name} (allowed: {', '.join(allowed)})")
        out.append(EffectInstance(name, location, {}))
    for item in params:
        key, sep, value = item.partition("=")
        if not sep:
            raise SpecError(f"--param: '{item}' is not KEY=VALUE")
        prefix, dot, pname = key.rpartition(".")
        targets = [e for e in out if (not dot or e.name == prefix) and pname in {p.name for p in e.effect.params}]
        if len(targets) != 1:
            known = sorted({f"{e.name}.{p.name}" for e in out for p in e.effect.params})
            raise SpecError(f"--param: '{key}' matches {len(targets)} of the effects (allowed: {', '.join(known) or 'none'})")
        spec = next(p for p in targets[0].effect.params if p.name == pname)
        try:
            number = float(value)
        except ValueError:
            raise SpecError(f"--param: {key} = '{value}' is not a number") from None
        if not spec.lo <= number <= spec.hi:
            raise SpecError(f"--param: {key} = {number:g} outside [{spec.lo:g}, {spec.hi:g}] {spec.unit}")
        targets[0].parameters[pname] = number
    return out
