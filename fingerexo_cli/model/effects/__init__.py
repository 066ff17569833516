"""Candidate effects a model may lack, for the discrepancy workflow: what an effect is
(:mod:`~fingerexo_cli.model.effects.base`), what a set of them does to a model
(:mod:`~fingerexo_cli.model.effects.plan`), the effects by where they act (``joint``, ``cable``, ``body``,
``muscle``, ``sensor``) and the library by name (:mod:`~fingerexo_cli.model.effects.library`)."""

from fingerexo_cli.model.effects.base import MIN_SPEED_RAD_S, Effect, Param, ScreenInputs
from fingerexo_cli.model.effects.library import (
    LIBRARY, EffectInstance, curve_of, family_of, forms_of, make_plan, parse_effects)
from fingerexo_cli.model.effects.muscle import passive_force_length
from fingerexo_cli.model.effects.plan import CableLosses, Plan, SensorCalibration, dead_band, lost_to_slack_N

__all__ = ["LIBRARY", "MIN_SPEED_RAD_S", "CableLosses", "Effect", "EffectInstance", "Param", "Plan", "ScreenInputs", "SensorCalibration", "curve_of",
           "dead_band", "family_of", "forms_of", "lost_to_slack_N", "make_plan", "parse_effects",
           "passive_force_length"]
