"""Effects along an exotendon (the device's cables, whose tension is measured at the motor): friction in
the sheath, linear and in the capstan form, and slack, taken up at once or gradually."""

from __future__ import annotations

import numpy as np

from fingerexo_cli.model.effects.base import TENDON_SMOOTHING_M_S, Effect, Param, ScreenInputs, span_of
from fingerexo_cli.model.effects.plan import lost_to_slack_N


class TendonFriction(Effect):
    """Direction-dependent force loss of an exotendon sliding in its sheath/guides (capstan-like: the
    friction force is proportional to the tension, f = mu T, and opposes the tendon's sliding). Acts as
    MuJoCo tendon ``frictionloss`` set each step to mu * T (a constraint: sticking is resolved exactly)."""
    name = "tendon_friction"
    kind = "exotendon"
    description = "exotendon friction proportional to tension (capstan-like)"
    params = (Param("mu", "-", 0.0, 0.8, 0.1),)
    mjcf = False

    def install(self, plan, location, p):
        plan.cables.mu[plan.exotendons.index(location)] += p["mu"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        i = ctx.exotendons.index(location)
        speed = np.einsum("sv,sv->s", ctx.tendon_jac[:, i], ctx.qvel)
        force = -ctx.tension[:, i] * np.tanh(speed / TENDON_SMOOTHING_M_S)      # along the tendon
        return (force[:, None] * ctx.tendon_jac[:, i])[None]

    def curve(self, p, grid, model, location):
        return p["mu"] * grid

    def curve_axis(self, visited, location):
        return span_of(visited[f"T_{location}"])


class TendonFrictionCapstan(TendonFriction):
    """Tendon-sheath friction in the capstan form (Euler-Eytelwein): a cable sliding over a curved sheath
    with friction coefficient mu over a wrap angle theta delivers T e^(-mu theta) at the finger while the
    motor pulls it in and T e^(+mu theta) while the finger draws it out, T the motor-side tension
    (Kaneko et al. 1991; Palli & Melchiorri 2006). A second form of ``tendon_friction`` (its linearised
    form, mu T both ways, is the case mu theta -> 0), screened with its regressor; the workflow chooses
    between the forms on the held-out trials. Acts as the exotendon's ``frictionloss``, set each step for
    the sliding direction."""
    name = "tendon_friction_capstan"
    description = "exotendon friction, capstan form T e^(-+mu theta) (direction-dependent, exponential)"
    params = (Param("mu_wrap", "-", 0.0, 1.5, 0.3),)
    screened = False

    def install(self, plan, location, p):
        plan.cables.wrap[plan.exotendons.index(location)] += p["mu_wrap"]

    def curve(self, p, grid, model, location):
        return -np.expm1(-p["mu_wrap"]) * grid        # the friction force while the motor pulls, N


class CableSlack(Effect):
    """Backlash in an exotendon: with the tension measured at the motor, the first T0 of it goes into
    taking up the cable's slack (against the sheath's return spring), so the finger feels
    max(T - T0, 0)."""
    name = "cable_slack"
    kind = "exotendon"
    description = "exotendon slack: transmitted tension max(T - T0, 0)"
    params = (Param("slack_N", "N", 0.0, 3.0, 0.3, shape=True),)
    mjcf = False

    def install(self, plan, location, p):
        plan.cables.slack_N[plan.exotendons.index(location)] += p["slack_N"]

    def shape_grid(self):
        return [{"slack_N": s} for s in (0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5)]

    def offset(self, ctx: ScreenInputs, location, shape):
        i = ctx.exotendons.index(location)
        lost = np.minimum(ctx.tension[:, i], shape["slack_N"])       # tension no longer reaching the finger
        return lost[:, None] * ctx.tendon_jac[:, i]                    # -J^T (T_eff - T) = +J^T lost

    def regressors(self, ctx: ScreenInputs, location, shape):
        return np.zeros((0, len(ctx.qpos), ctx.model.nv))

    def curve(self, p, grid, model, location):
        return np.maximum(grid - p["slack_N"], 0.0)

    def curve_axis(self, visited, location):
        return span_of(visited[f"T_{location}"])


class CableSlackSmooth(CableSlack):
    """Slack taken up gradually: the cable straightens and its sheath's return spring stiffens as the
    tension rises, so the finger feels T - T1 (1 - e^(-T/T1)) (T^2 / 2 T1 at first, T - T1 once taut)
    instead of the dead zone max(T - T0, 0) of ``cable_slack``, of which this is a smooth form."""
    name = "cable_slack_smooth"
    description = "exotendon slack taken up gradually: T - T1 (1 - exp(-T/T1))"
    screened = False

    def install(self, plan, location, p):
        plan.cables.slack_smooth_N[plan.exotendons.index(location)] += p["slack_N"]

    def shape_grid(self):
        return [{}]

    def offset(self, ctx: ScreenInputs, location, shape):
        i = ctx.exotendons.index(location)
        lost = lost_to_slack_N(ctx.tension[:, i], 0.0, shape["slack_N"])
        return lost[:, None] * ctx.tendon_jac[:, i]

    def curve(self, p, grid, model, location):
        return grid - lost_to_slack_N(grid, 0.0, p["slack_N"])
