"""Effects of a body's mass distribution: its mass scaled, and its centre of mass moved as well."""

from __future__ import annotations

import mujoco
import numpy as np

from fingerexo_cli.model.effects.base import ConstantEffect, EditedForm, Param, ScreenInputs


class SegmentMass(ConstantEffect):
    """Mass (and inertia, about the fixed centre of mass) of a body scaled by s."""
    name = "segment_mass"
    kind = "body"
    description = "mass and inertia scale of a body"
    params = (Param("scale", "-", 0.2, 10.0, 1.5),)
    curve_param = "scale"
    curve_minus = 1.0

    def install(self, plan, location, p):
        m = plan.model
        b = m.body(location).id
        m.body_mass[b] *= p["scale"]
        m.body_inertia[b] *= p["scale"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        return ctx.mass_regressor(location)[None]        # tau_eff = (scale - 1) R: coefficient = scale

    def offset(self, ctx: ScreenInputs, location, shape):
        return -ctx.mass_regressor(location)


def com_direction(model: mujoco.MjModel, body: int) -> np.ndarray:
    """Unit vector from a body's origin (its joint) to its centre of mass (x where they coincide)."""
    r = np.array(model.body_ipos[body])
    n = np.linalg.norm(r)
    return r / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


class SegmentMassCom(EditedForm, SegmentMass):
    """A segment's mass distribution off in two ways: its mass (and inertia about its centre of mass)
    scaled by s, and its centre of mass moved by d along the line from the body's joint to the nominal
    centre of mass (an added device part sitting distally: d > 0). A form of ``segment_mass`` (d = 0 is
    that form); the gravitational moment scales by s (r + d) / r, the inertia about the joint by more
    than the mass. Its curve is that first-moment change, s (r + d) / r - 1."""
    name = "segment_mass_com"
    description = "mass scale and centre-of-mass shift of a body"
    params = (Param("scale", "-", 0.2, 10.0, 1.5), Param("com_shift_m", "m", -0.01, 0.01, 0.002))
    screened = False
    nested_start = {"com_shift_m": 0.0}

    def install(self, plan, location, p):
        super().install(plan, location, p)
        m = plan.model
        b = m.body(location).id
        m.body_ipos[b] += p["com_shift_m"] * com_direction(m, b)

    def curve(self, p, grid, model, location):
        r = float(np.linalg.norm(model.body_ipos[model.body(location).id]))
        return np.full_like(grid, p["scale"] * (r + p["com_shift_m"]) / max(r, 1e-9) - 1.0)
