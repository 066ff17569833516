"""Effects on a muscle's passive (parallel elastic) force: scaled, and moved along the length axis."""

from __future__ import annotations

import mujoco
import numpy as np

from fingerexo_cli.model.effects.base import ConstantEffect, EditedForm, Param, ScreenInputs
from fingerexo_cli.model.index import named


def passive_force_length(prm: np.ndarray, length: np.ndarray) -> np.ndarray:
    """MuJoCo's muscle passive force-length curve (mju_muscleBias) per unit peak force, at normalised
    fibre lengths ``length`` (L = 1 optimal), for a muscle's bias parameters ``prm``."""
    unit = np.array(prm[:9], float)
    unit[0:2] = (0.0, 1.0)        # L = len for lengthrange (0, 1)
    unit[2] = 1.0                 # unit peak force
    return np.array([-mujoco.mju_muscleBias(float(x), np.array([0.0, 1.0]), 1.0, unit) for x in np.atleast_1d(length)])


class PassiveMuscleScale(ConstantEffect):
    """Passive (parallel elastic) force of a muscle scaled by s (MuJoCo muscle ``fpmax`` x s)."""
    name = "passive_muscle_scale"
    kind = "muscle"
    description = "scale of a muscle's passive force"
    params = (Param("scale", "-", 0.0, 10.0, 2.0),)
    curve_param = "scale"
    curve_minus = 1.0

    def install(self, plan, location, p):
        m = plan.model
        a = named(m).actuator(location)
        m.actuator_biasprm[a, 7] *= p["scale"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        return ctx.muscle_passive(location)[None]       # tau_eff = (scale - 1) Q_p: coefficient = scale

    def offset(self, ctx: ScreenInputs, location, shape):
        return -ctx.muscle_passive(location)

    def curve(self, p, grid, model, location):
        """The added passive force per unit peak force, (s - 1) f_p(L), over the normalised lengths ``grid``."""
        return (p["scale"] - 1.0) * passive_force_length(model.actuator_biasprm[named(model).actuator(location)], grid)

    def curve_axis(self, visited, location):
        return np.linspace(0.75, 1.6, 35)     # normalised fibre lengths from slack to well stretched


class PassiveMuscleShift(EditedForm, PassiveMuscleScale):
    """A muscle's passive force-length curve moved along the length axis by delta (in optimal fibre
    lengths; delta > 0: the passive force sets in earlier, as for a shortened slack length or a mild
    contracture) and scaled by s: f = s f_p(L + delta). A form of ``passive_muscle_scale`` (delta = 0 is
    that form). MuJoCo: the bias parameters' operating range [L_lo, L_hi] moved by delta (the active
    force-length curve, from the gain parameters, is unchanged)."""
    name = "passive_muscle_shift"
    description = "scale and length shift of a muscle's passive force"
    params = (Param("scale", "-", 0.0, 10.0, 2.0), Param("shift", "L_opt", -0.3, 0.3, 0.05))
    screened = False
    nested_start = {"shift": 0.0}

    def install(self, plan, location, p):
        super().install(plan, location, p)
        plan.model.actuator_biasprm[named(plan.model).actuator(location), 0:2] += p["shift"]

    def curve(self, p, grid, model, location):
        prm = model.actuator_biasprm[named(model).actuator(location)]
        return p["scale"] * passive_force_length(prm, grid + p["shift"]) - passive_force_length(prm, grid)
