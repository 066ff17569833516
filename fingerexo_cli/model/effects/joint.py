"""Effects at a joint (a finger joint, or an exoskeleton joint for the strap's): passive stiffness of
two shapes, damping, dry friction with and without the Stribeck peak, the drive's reflected inertia,
a shifted resting angle, and the strap's compliance with and without free play."""

from __future__ import annotations

import numpy as np

from fingerexo_cli.model.effects.base import (
    FRICTION_SMOOTHING_RAD_S, MIN_SPEED_RAD_S, ConstantEffect, Effect, Param, ScreenInputs, dof_of, joint_column,
    qadr_of, span_of)
from fingerexo_cli.model.effects.plan import (
    CubicMoment, DeadBandMoment, DoubleExponentialMoment, PowerLawDamping, StribeckFriction, dead_band)
from fingerexo_cli.model.index import named


class NonlinearPassiveStiffness(Effect):
    """Double-exponential passive joint moment (the form Kuo & Deshpande 2012 fitted to the index MCP's
    passive moment, "Muscle-tendon units provide limited contributions to the passive stiffness of the
    index finger metacarpophalangeal joint", J Biomech 45:2531):

        tau(q) = k_ext exp(-(q - q_lo) / w) - k_flex exp((q - q_hi) / w)

    rising toward the ends of the joint's range [q_lo, q_hi] (its MJCF range), on top of the model's
    linear stiffness. k_ext, k_flex (N m) are the moments at the range ends; w (rad) the decay width.
    """
    name = "nonlinear_passive_stiffness"
    kind = "joint"
    description = "double-exponential passive joint moment near the range ends"
    params = (Param("k_ext_Nm", "N m", 0.0, 0.2, 0.01), Param("k_flex_Nm", "N m", 0.0, 0.2, 0.01),
              Param("width_rad", "rad", 0.1, 1.0, 0.35, shape=True))
    mjcf = False

    def install(self, plan, location, p):
        m = plan.model
        lo, hi = m.jnt_range[named(m).joint(location)]
        plan.exponential_moments.append(DoubleExponentialMoment(
            dof_of(m, location), qadr_of(m, location), float(lo), float(hi), p["k_ext_Nm"], p["k_flex_Nm"],
            p["width_rad"]))

    def shape_grid(self):
        return [{"width_rad": w} for w in (0.2, 0.35, 0.6)]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        lo, hi = m.jnt_range[named(m).joint(location)]
        q = ctx.qpos[:, qadr_of(m, location)]
        w = shape["width_rad"]
        out = np.zeros((2, len(q), m.nv))
        out[0, :, dof_of(m, location)] = np.exp(-(q - lo) / w)
        out[1, :, dof_of(m, location)] = -np.exp((q - hi) / w)
        return out

    def curve(self, p, grid, model, location):
        lo, hi = model.jnt_range[named(model).joint(location)]
        return p["k_ext_Nm"] * np.exp(-(grid - lo) / p["width_rad"]) - p["k_flex_Nm"] * np.exp((grid - hi) / p["width_rad"])

    def curve_axis(self, visited, location):
        return span_of(visited[f"q_{location}"])


class NonlinearPassiveStiffnessCubic(NonlinearPassiveStiffness):
    """Passive joint moment of another shape: a cubic (hardening) spring about the joint's own resting
    angle q_s (its MJCF ``springref``), on top of the model's linear stiffness,

        tau(q) = -k3 (q - q_s)^3,

    odd and stiffening over the whole range, where the double-exponential form of
    ``nonlinear_passive_stiffness`` is flat in mid-range and rises only near the range ends. A form of
    that effect (model selection between the two at the location named)."""
    name = "nonlinear_passive_stiffness_cubic"
    description = "cubic (hardening) passive joint moment about the resting angle"
    params = (Param("k3_Nm_per_rad3", "N m/rad^3", 0.0, 0.2, 0.005),)
    screened = False

    def install(self, plan, location, p):
        m = plan.model
        plan.cubic_moments.append(CubicMoment(dof_of(m, location), qadr_of(m, location),
                                              float(m.qpos_spring[qadr_of(m, location)]), p["k3_Nm_per_rad3"]))

    def shape_grid(self):
        return [{}]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        q = ctx.qpos[:, qadr_of(m, location)] - m.qpos_spring[qadr_of(m, location)]
        return joint_column(m, location, -q**3)

    def curve(self, p, grid, model, location):
        return -p["k3_Nm_per_rad3"] * (grid - model.qpos_spring[qadr_of(model, location)]) ** 3


class JointDamping(Effect):
    """Joint damping, viscous (n = 1) or power-law as in Esteki & Mansour 1996 (J Biomech 29):
    tau = -c sign(v) |v|^n. Integrated implicitly by MuJoCo as a velocity-dependent dof damping
    c |v|^(n-1) (|v| floored at MIN_SPEED_RAD_S)."""
    name = "joint_damping"
    kind = "joint"
    description = "extra joint damping, tau = -c sign(v)|v|^n"
    params = (Param("c_Nms", "N m (s/rad)^n", 0.0, 0.05, 5e-4), Param("exponent", "-", 0.3, 1.5, 1.0, shape=True))
    mjcf = False              # only when n = 1 (then dof damping)

    def install(self, plan, location, p):
        m = plan.model
        dof = dof_of(m, location)
        if abs(p["exponent"] - 1.0) < 1e-9:
            m.dof_damping[dof] += p["c_Nms"]
            return
        plan.power_damping.append(PowerLawDamping(dof, float(m.dof_damping[dof]), p["c_Nms"], p["exponent"]))

    def shape_grid(self):
        return [{"exponent": n} for n in (0.5, 1.0)]

    def regressors(self, ctx: ScreenInputs, location, shape):
        v = ctx.qvel[:, dof_of(ctx.model, location)]
        speed = np.maximum(np.abs(v), MIN_SPEED_RAD_S)
        return joint_column(ctx.model, location, -v * speed ** (shape["exponent"] - 1.0))

    def curve(self, p, grid, model, location):
        return -p["c_Nms"] * grid * np.maximum(np.abs(grid), MIN_SPEED_RAD_S) ** (p["exponent"] - 1.0)

    def curve_axis(self, visited, location):
        return span_of(visited[f"v_{location}"])


class CoulombFriction(Effect):
    """Dry friction at a joint: a constant moment f (N m) opposing motion (MJCF dof ``frictionloss``)."""
    name = "coulomb_friction"
    kind = "joint"
    description = "dry joint friction (frictionloss)"
    params = (Param("f_Nm", "N m", 0.0, 0.05, 2e-3),)

    def install(self, plan, location, p):
        plan.model.dof_frictionloss[dof_of(plan.model, location)] += p["f_Nm"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        v = ctx.qvel[:, dof_of(ctx.model, location)]
        return joint_column(ctx.model, location, -np.tanh(v / FRICTION_SMOOTHING_RAD_S))

    def curve(self, p, grid, model, location):
        return -p["f_Nm"] * np.sign(grid)

    def curve_axis(self, visited, location):
        return np.array([-1.0, 1.0])


class CoulombFrictionStribeck(CoulombFriction):
    """Dry friction with the Stribeck effect: a breakaway moment f_s = ratio x f_c at rest that falls to
    the Coulomb level f_c as the joint slides faster than v_s (f(v) = f_c + (f_s - f_c) e^-(v/v_s)^2;
    Armstrong-Helouvry et al. 1994). A form of ``coulomb_friction`` (ratio 1 is that form), screened with
    its regressor. Acts as the dof's ``frictionloss`` set each step for the joint's speed (a constraint:
    sticking is resolved exactly)."""
    name = "coulomb_friction_stribeck"
    description = "dry joint friction with a Stribeck breakaway peak"
    params = (Param("f_Nm", "N m", 0.0, 0.05, 2e-3), Param("ratio", "-", 1.0, 4.0, 2.0, shape=True),
              Param("v_s_rad_s", "rad/s", 0.02, 2.0, 0.3, shape=True))
    reduces_to = {"ratio": 1.0}
    mjcf = False
    screened = False

    def install(self, plan, location, p):
        dof = dof_of(plan.model, location)
        plan.stribeck.append(StribeckFriction(dof, float(plan.model.dof_frictionloss[dof]), p["f_Nm"],
                                              p["f_Nm"] * p["ratio"], p["v_s_rad_s"]))

    def curve(self, p, grid, model, location):
        level = p["f_Nm"] * (1 + (p["ratio"] - 1) * np.exp(-(grid / p["v_s_rad_s"]) ** 2))
        return -level * np.sign(grid)

    def curve_axis(self, visited, location):
        return span_of(visited[f"v_{location}"])


class ActuatorInertia(Effect):
    """Reflected inertia of the device's drive at a joint (MJCF ``armature``, kg m^2)."""
    name = "actuator_inertia"
    kind = "joint"
    description = "reflected actuator inertia (armature)"
    params = (Param("inertia_kgm2", "kg m^2", 0.0, 1e-3, 2e-5),)

    def install(self, plan, location, p):
        plan.model.dof_armature[dof_of(plan.model, location)] += p["inertia_kgm2"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        return joint_column(ctx.model, location, -ctx.qacc[:, dof_of(ctx.model, location)])

    def curve(self, p, grid, model, location):
        return -p["inertia_kgm2"] * grid

    def curve_axis(self, visited, location):
        return span_of(visited[f"a_{location}"])


class JointOffset(ConstantEffect):
    """A shifted resting angle of a joint's passive spring (MJCF ``springref``), delta in rad: a
    misplaced anatomical zero or a misaligned joint centre."""
    name = "joint_offset"
    kind = "joint"
    description = "shift of the joint's passive resting angle (springref)"
    params = (Param("delta_rad", "rad", -0.5, 0.5, 0.05),)
    curve_param = "delta_rad"

    def install(self, plan, location, p):
        m = plan.model
        m.qpos_spring[qadr_of(m, location)] += p["delta_rad"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        return joint_column(m, location, np.full(len(ctx.qpos), m.jnt_stiffness[named(m).joint(location)]))


class InterfaceCompliance(Effect):
    """Compliance of the strap between an exoskeleton link and its phalanx: the nominal strap is a
    free hinge about the exoskeleton joint; a real cuff resists the link's rotation relative to the
    phalanx like a torsional spring of stiffness k (N m/rad) about the link's rest angle."""
    name = "interface_compliance"
    kind = "exo_joint"
    description = "strap (human-robot interface) torsional stiffness"
    params = (Param("k_Nm_per_rad", "N m/rad", 0.0, 0.2, 0.01),)

    def install(self, plan, location, p):
        m = plan.model
        m.jnt_stiffness[named(m).joint(location)] += p["k_Nm_per_rad"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        return joint_column(m, location, -(ctx.qpos[:, qadr_of(m, location)] - m.qpos_spring[qadr_of(m, location)]))

    def curve(self, p, grid, model, location):
        return -p["k_Nm_per_rad"] * (grid - model.qpos_spring[qadr_of(model, location)])

    def curve_axis(self, visited, location):
        return span_of(visited[f"q_{location}"])


class InterfaceComplianceDeadband(InterfaceCompliance):
    """A loose strap: the link turns freely within +-delta of its rest angle q_s before the cuff's
    torsional stiffness k takes up the load (free play, then the linear strap),

        tau(q) = -k sign(q - q_s) max(|q - q_s| - delta, 0),

    a form of ``interface_compliance`` (delta = 0 is that form). Acts as a joint moment each step."""
    name = "interface_compliance_deadband"
    description = "strap free play +-delta, then torsional stiffness"
    params = (Param("k_Nm_per_rad", "N m/rad", 0.0, 0.2, 0.01), Param("play_rad", "rad", 0.0, 0.3, 0.05, shape=True))
    mjcf = False
    screened = False
    nested_start = {"play_rad": 0.0}

    def install(self, plan, location, p):
        m = plan.model
        plan.dead_band_moments.append(DeadBandMoment(dof_of(m, location), qadr_of(m, location),
                                                     float(m.qpos_spring[qadr_of(m, location)]), p["k_Nm_per_rad"],
                                                     p["play_rad"]))

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        x = ctx.qpos[:, qadr_of(m, location)] - m.qpos_spring[qadr_of(m, location)]
        return joint_column(m, location, -dead_band(x, shape["play_rad"]))

    def curve(self, p, grid, model, location):
        return -p["k_Nm_per_rad"] * dead_band(grid - model.qpos_spring[qadr_of(model, location)], p["play_rad"])
