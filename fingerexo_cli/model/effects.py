"""The library of candidate effects a model may lack (paper §5.3 and the everyday ones of real rigs).

Each effect is a small class: a name, a kind of location (a finger joint, an exoskeleton joint, an
exotendon, a body, a muscle or an output channel), physical parameters with units and bounds, and how
it acts. An effect acts in one or more of four ways, collected in a :class:`Plan`:

* an edit of the MuJoCo model (MJCF-expressible: damping, frictionloss, armature, springref, stiffness,
  body mass, muscle passive force);
* a generalised force computed each physics step from the state (nonlinear joint moments);
* a change of the exotendon force transmitted to the finger (friction, slack);
* a change of what the sensors read (offset).

Sign conventions: joint angles flexion positive; a generalised force tau_eff adds to the equations of
motion M qdd + c = tau_known + tau_eff. For screening, :meth:`Effect.regressors` gives tau_eff as a
linear function of the parameters (at fixed shape parameters), so the effect can be fitted to the
inverse-dynamics residual by linear least squares.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from fingerexo_cli.errors import SpecError
from fingerexo_cli.model.index import named

FRICTION_SMOOTHING_RAD_S = 0.05     # tanh(v / v0) stands for sign(v) in the screening regressors
TENDON_SMOOTHING_M_S = 0.002
MIN_SPEED_RAD_S = 0.01              # power-law damping: |v| is floored here (n < 1 diverges at rest)


def dead_band(x: np.ndarray, play: np.ndarray | float) -> np.ndarray:
    """x less the free play: 0 for |x| <= play, sign(x) (|x| - play) beyond."""
    return np.sign(x) * np.maximum(np.abs(x) - play, 0.0)


def lost_to_slack_N(tension_N, slack_N, smooth_N):
    """Tension spent taking up an exotendon's slack: min(T, T0) for slack taken up at once (a dead zone:
    the finger feels max(T - T0, 0)), T1 (1 - e^(-T/T1)) for slack taken up gradually (the finger feels
    T - T1 (1 - e^(-T/T1)): T^2 / 2 T1 at first, T - T1 once taut); the two add."""
    smooth = np.asarray(smooth_N, float)
    safe = np.where(smooth > 0, smooth, 1.0)
    gradual = np.where(smooth > 0, -safe * np.expm1(-np.maximum(tension_N, 0.0) / safe), 0.0)
    hard = np.minimum(tension_N, slack_N)
    return hard + np.minimum(gradual, np.maximum(tension_N - hard, 0.0))


@dataclass(frozen=True)
class Param:
    name: str
    unit: str
    lo: float
    hi: float
    typical: float        # a physically typical magnitude: scale for the fits and the finite differences
    shape: bool = False   # nonlinear ("shape") parameter: gridded in screening, fitted in refinement


@dataclass
class Plan:
    """Everything a set of effects does to a nominal model, in arrays the replay loop reads."""
    model: mujoco.MjModel
    exotendons: list[str]
    nl_dof: list[int] = field(default_factory=list)          # nonlinear passive stiffness terms
    nl_qadr: list[int] = field(default_factory=list)
    nl_lo: list[float] = field(default_factory=list)
    nl_hi: list[float] = field(default_factory=list)
    nl_k_ext: list[float] = field(default_factory=list)
    nl_k_flex: list[float] = field(default_factory=list)
    nl_width: list[float] = field(default_factory=list)
    pd_dof: list[int] = field(default_factory=list)          # power-law damping: dof_damping set per step
    pd_base: list[float] = field(default_factory=list)
    pd_coef: list[float] = field(default_factory=list)
    pd_exp: list[float] = field(default_factory=list)
    cu_dof: list[int] = field(default_factory=list)          # cubic passive stiffness terms
    cu_qadr: list[int] = field(default_factory=list)
    cu_rest: list[float] = field(default_factory=list)
    cu_k3: list[float] = field(default_factory=list)
    db_dof: list[int] = field(default_factory=list)          # strap free play (dead band) terms
    db_qadr: list[int] = field(default_factory=list)
    db_rest: list[float] = field(default_factory=list)
    db_k: list[float] = field(default_factory=list)
    db_play: list[float] = field(default_factory=list)
    st_dof: list[int] = field(default_factory=list)          # Stribeck friction: dof_frictionloss set per step
    st_base: list[float] = field(default_factory=list)
    st_coulomb: list[float] = field(default_factory=list)
    st_static: list[float] = field(default_factory=list)
    st_speed: list[float] = field(default_factory=list)
    tendon_mu: np.ndarray = None                             # per exotendon: friction force = mu * tension
    tendon_wrap: np.ndarray = None                           # per exotendon: capstan mu * wrap angle (rad)
    slack_N: np.ndarray = None                               # per exotendon: tension taken up by slack
    slack_smooth_N: np.ndarray = None                        # per exotendon: slack taken up gradually
    sensor_offset_rad: dict[str, float] = field(default_factory=dict)
    sensor_gain: dict[str, float] = field(default_factory=dict)     # measured q = (1 + g) q + offset
    _moments: list | None = field(default=None, repr=False)

    def __post_init__(self):
        n = len(self.exotendons)
        self.tendon_mu = np.zeros(n) if self.tendon_mu is None else self.tendon_mu
        self.tendon_wrap = np.zeros(n) if self.tendon_wrap is None else self.tendon_wrap
        self.slack_N = np.zeros(n) if self.slack_N is None else self.slack_N
        self.slack_smooth_N = np.zeros(n) if self.slack_smooth_N is None else self.slack_smooth_N

    def lost_N(self, tension_N: np.ndarray) -> np.ndarray:
        """Tension taken up by the exotendons' slack for measured tensions (exotendons x samples or a vector)."""
        shape = (-1,) + (1,) * (np.ndim(tension_N) - 1)
        return lost_to_slack_N(tension_N, self.slack_N.reshape(shape), self.slack_smooth_N.reshape(shape))

    def transmitted(self, tension_N: np.ndarray) -> np.ndarray:
        """Tension reaching the finger for measured tensions (exotendons x samples or a vector)."""
        return tension_N - self.lost_N(tension_N)

    def to_sensor(self, joint: str, q: np.ndarray) -> np.ndarray:
        """What the angle sensor of ``joint`` reads for the true angle ``q``."""
        return (1.0 + self.sensor_gain.get(joint, 0.0)) * q + self.sensor_offset_rad.get(joint, 0.0)

    def from_sensor(self, joint: str, reading: np.ndarray) -> np.ndarray:
        """The true angle of ``joint`` for its sensor's ``reading``."""
        return (reading - self.sensor_offset_rad.get(joint, 0.0)) / (1.0 + self.sensor_gain.get(joint, 0.0))

    @property
    def per_step(self) -> bool:
        return bool(self.nl_dof or self.cu_dof or self.db_dof or self.pd_dof or self.st_dof or np.any(self.tendon_mu)
                    or np.any(self.tendon_wrap))

    @property
    def has_passive_moments(self) -> bool:
        return bool(self.nl_dof or self.cu_dof or self.db_dof)

    def add_passive_moments(self, qpos: np.ndarray, qfrc: np.ndarray) -> None:
        """Add the nonlinear passive joint moments (double-exponential, cubic and dead-band forms) at
        ``qpos`` to the generalised force ``qfrc`` (in place)."""
        if self._moments is None:       # (the effects are installed before the first step)
            ints = (self.nl_dof, self.nl_qadr, self.cu_dof, self.cu_qadr, self.db_dof, self.db_qadr)
            floats = (self.nl_lo, self.nl_hi, self.nl_k_ext, self.nl_k_flex, self.nl_width, self.cu_rest, self.cu_k3,
                      self.db_rest, self.db_k, self.db_play)
            self._moments = [np.asarray(x, int) for x in ints] + [np.asarray(x, float) for x in floats]
        (nl_dof, nl_qadr, cu_dof, cu_qadr, db_dof, db_qadr,
         lo, hi, k_ext, k_flex, width, rest, k3, db_rest, db_k, db_play) = self._moments
        if nl_dof.size:
            q = qpos[nl_qadr]
            qfrc[nl_dof] += k_ext * np.exp(-(q - lo) / width) - k_flex * np.exp((q - hi) / width)
        if cu_dof.size:
            qfrc[cu_dof] -= k3 * (qpos[cu_qadr] - rest) ** 3
        if db_dof.size:
            qfrc[db_dof] -= db_k * dead_band(qpos[db_qadr] - db_rest, db_play)

    def stribeck_frictionloss(self, speed: np.ndarray) -> np.ndarray:
        """The friction level of the Stribeck dofs at joint speeds ``speed``: f_c + (f_s - f_c) e^-(v/v_s)^2
        on top of the dof's own frictionloss (the breakaway level f_s at rest, f_c when sliding fast)."""
        c, st, vs = (np.asarray(x) for x in (self.st_coulomb, self.st_static, self.st_speed))
        return np.asarray(self.st_base) + c + (st - c) * np.exp(-(speed / vs) ** 2)

    def tendon_friction_N(self, tension_N: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
        """Friction force (>= 0, opposing the sliding) on each exotendon for its motor-side tension and
        its sliding speed (+: lengthening, away from the motor): the linear form mu T, plus the capstan
        form T (1 - e^-a) while the motor reels the cable in and T (e^a - 1) while the finger draws it
        out (a = mu x wrap angle; Euler-Eytelwein: the tension at the finger is T e^-+a). Both reduce to
        a T for small a."""
        reeled_in, drawn_out = self.tendon_friction_factors()
        return tension_N * np.where(speed_m_s < 0.0, reeled_in, drawn_out)

    def tendon_friction_factors(self) -> tuple[np.ndarray, np.ndarray]:
        """Friction per newton of motor-side tension (:meth:`tendon_friction_N`) while the motor reels each
        exotendon in, mu + 1 - e^-a, and while the finger draws it out, mu + e^a - 1."""
        a = self.tendon_wrap
        return self.tendon_mu + -np.expm1(-a), self.tendon_mu + np.expm1(a)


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

    mjcf = True               # fully expressible as an MJCF edit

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

    tau_by_edit = False       # True: tau is the inverse-dynamics force of the edited model (no regressors)

    def tau(self, ctx: ScreenInputs, location: str, p: dict[str, float]) -> np.ndarray:
        """tau_eff (n_samples, nv) at parameters ``p``: the regressors times the linear parameters, plus
        the offset (what a named effect takes off the inverse-dynamics residual); for an effect that is
        an edit of the model (``tau_by_edit``), the nominal F less the edited model's F."""
        if self.tau_by_edit:
            return ctx.force_change(make_plan(ctx.model, ctx.exotendons, [EffectInstance(self.name, location, p)]).model)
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


def _dof(model, joint: str) -> int:
    return int(named(model).dof(joint))


def _qadr(model, joint: str) -> int:
    return int(named(model).qpos(joint))


def _span(x: np.ndarray, n: int = 41) -> np.ndarray:
    lo, hi = np.percentile(x, [1, 99])
    return np.linspace(lo, hi, n)


class ConstantEffect(Effect):
    """An effect summed up by one parameter (an offset, or a scale whose excess over 1 is compared)."""
    curve_param = ""
    curve_minus = 0.0

    def curve(self, p, grid, model, location):
        return np.full_like(grid, p[self.curve_param] - self.curve_minus)

    def curve_axis(self, visited, location):
        return np.zeros(1)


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
        plan.nl_dof.append(_dof(m, location))
        plan.nl_qadr.append(_qadr(m, location))
        plan.nl_lo.append(float(lo))
        plan.nl_hi.append(float(hi))
        plan.nl_k_ext.append(p["k_ext_Nm"])
        plan.nl_k_flex.append(p["k_flex_Nm"])
        plan.nl_width.append(p["width_rad"])

    def shape_grid(self):
        return [{"width_rad": w} for w in (0.2, 0.35, 0.6)]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        lo, hi = m.jnt_range[named(m).joint(location)]
        q = ctx.qpos[:, _qadr(m, location)]
        w = shape["width_rad"]
        out = np.zeros((2, len(q), m.nv))
        out[0, :, _dof(m, location)] = np.exp(-(q - lo) / w)
        out[1, :, _dof(m, location)] = -np.exp((q - hi) / w)
        return out

    def curve(self, p, grid, model, location):
        lo, hi = model.jnt_range[named(model).joint(location)]
        return p["k_ext_Nm"] * np.exp(-(grid - lo) / p["width_rad"]) - p["k_flex_Nm"] * np.exp((grid - hi) / p["width_rad"])

    def curve_axis(self, visited, location):
        return _span(visited[f"q_{location}"])


class NonlinearPassiveStiffnessCubic(Effect):
    """Passive joint moment of another shape: a cubic (hardening) spring about the joint's own resting
    angle q_s (its MJCF ``springref``), on top of the model's linear stiffness,

        tau(q) = -k3 (q - q_s)^3,

    odd and stiffening over the whole range, where the double-exponential form of
    ``nonlinear_passive_stiffness`` is flat in mid-range and rises only near the range ends. A form of
    that effect (model selection between the two at the location named)."""
    name = "nonlinear_passive_stiffness_cubic"
    family = "nonlinear_passive_stiffness"
    kind = "joint"
    description = "cubic (hardening) passive joint moment about the resting angle"
    params = (Param("k3_Nm_per_rad3", "N m/rad^3", 0.0, 0.2, 0.005),)
    mjcf = False
    screened = False

    def install(self, plan, location, p):
        m = plan.model
        plan.cu_dof.append(_dof(m, location))
        plan.cu_qadr.append(_qadr(m, location))
        plan.cu_rest.append(float(m.qpos_spring[_qadr(m, location)]))
        plan.cu_k3.append(p["k3_Nm_per_rad3"])

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        q = ctx.qpos[:, _qadr(m, location)] - m.qpos_spring[_qadr(m, location)]
        out = np.zeros((1, len(q), m.nv))
        out[0, :, _dof(m, location)] = -q**3
        return out

    def curve(self, p, grid, model, location):
        return -p["k3_Nm_per_rad3"] * (grid - model.qpos_spring[_qadr(model, location)]) ** 3

    def curve_axis(self, visited, location):
        return _span(visited[f"q_{location}"])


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
        dof = _dof(m, location)
        if abs(p["exponent"] - 1.0) < 1e-9:
            m.dof_damping[dof] += p["c_Nms"]
            return
        plan.pd_dof.append(dof)
        plan.pd_base.append(float(m.dof_damping[dof]))
        plan.pd_coef.append(p["c_Nms"])
        plan.pd_exp.append(p["exponent"])

    def shape_grid(self):
        return [{"exponent": n} for n in (0.5, 1.0)]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        v = ctx.qvel[:, _dof(m, location)]
        out = np.zeros((1, len(v), m.nv))
        speed = np.maximum(np.abs(v), MIN_SPEED_RAD_S)
        out[0, :, _dof(m, location)] = -v * speed ** (shape["exponent"] - 1.0)
        return out

    def curve(self, p, grid, model, location):
        return -p["c_Nms"] * grid * np.maximum(np.abs(grid), MIN_SPEED_RAD_S) ** (p["exponent"] - 1.0)

    def curve_axis(self, visited, location):
        return _span(visited[f"v_{location}"])


class CoulombFriction(Effect):
    """Dry friction at a joint: a constant moment f (N m) opposing motion (MJCF dof ``frictionloss``)."""
    name = "coulomb_friction"
    kind = "joint"
    description = "dry joint friction (frictionloss)"
    params = (Param("f_Nm", "N m", 0.0, 0.05, 2e-3),)

    def install(self, plan, location, p):
        plan.model.dof_frictionloss[_dof(plan.model, location)] += p["f_Nm"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        v = ctx.qvel[:, _dof(m, location)]
        out = np.zeros((1, len(v), m.nv))
        out[0, :, _dof(m, location)] = -np.tanh(v / FRICTION_SMOOTHING_RAD_S)
        return out

    def curve(self, p, grid, model, location):
        return -p["f_Nm"] * np.sign(grid)

    def curve_axis(self, visited, location):
        return np.array([-1.0, 1.0])


class CoulombFrictionStribeck(Effect):
    """Dry friction with the Stribeck effect: a breakaway moment f_s = ratio x f_c at rest that falls to
    the Coulomb level f_c as the joint slides faster than v_s (f(v) = f_c + (f_s - f_c) e^-(v/v_s)^2;
    Armstrong-Helouvry et al. 1994). A form of ``coulomb_friction`` (ratio 1 is that form). Acts as the dof's
    ``frictionloss`` set each step for the joint's speed (a constraint: sticking is resolved exactly)."""
    name = "coulomb_friction_stribeck"
    family = "coulomb_friction"
    kind = "joint"
    description = "dry joint friction with a Stribeck breakaway peak"
    params = (Param("f_Nm", "N m", 0.0, 0.05, 2e-3), Param("ratio", "-", 1.0, 4.0, 2.0, shape=True),
              Param("v_s_rad_s", "rad/s", 0.02, 2.0, 0.3, shape=True))
    reduces_to = {"ratio": 1.0}
    mjcf = False
    screened = False

    def install(self, plan, location, p):
        dof = _dof(plan.model, location)
        plan.st_dof.append(dof)
        plan.st_base.append(float(plan.model.dof_frictionloss[dof]))
        plan.st_coulomb.append(p["f_Nm"])
        plan.st_static.append(p["f_Nm"] * p["ratio"])
        plan.st_speed.append(p["v_s_rad_s"])

    def regressors(self, ctx: ScreenInputs, location, shape):
        return LIBRARY["coulomb_friction"].regressors(ctx, location, shape)

    def curve(self, p, grid, model, location):
        level = p["f_Nm"] * (1 + (p["ratio"] - 1) * np.exp(-(grid / p["v_s_rad_s"]) ** 2))
        return -level * np.sign(grid)

    def curve_axis(self, visited, location):
        return _span(visited[f"v_{location}"])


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
        plan.tendon_mu[plan.exotendons.index(location)] += p["mu"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        i = ctx.exotendons.index(location)
        speed = np.einsum("sv,sv->s", ctx.tendon_jac[:, i], ctx.qvel)
        force = -ctx.tension[:, i] * np.tanh(speed / TENDON_SMOOTHING_M_S)      # along the tendon
        return (force[:, None] * ctx.tendon_jac[:, i])[None]

    def curve(self, p, grid, model, location):
        return p["mu"] * grid

    def curve_axis(self, visited, location):
        return _span(visited[f"T_{location}"])


class TendonFrictionCapstan(Effect):
    """Tendon-sheath friction in the capstan form (Euler-Eytelwein): a cable sliding over a curved sheath
    with friction coefficient mu over a wrap angle theta delivers T e^(-mu theta) at the finger while the
    motor pulls it in and T e^(+mu theta) while the finger draws it out, T the motor-side tension
    (Kaneko et al. 1991; Palli & Melchiorri 2006). A second form of ``tendon_friction`` (its linearised
    form, mu T both ways, is the case mu theta -> 0); the workflow chooses between the forms on the
    held-out trials. Acts as the exotendon's ``frictionloss``, set each step for the sliding direction."""
    name = "tendon_friction_capstan"
    family = "tendon_friction"
    kind = "exotendon"
    description = "exotendon friction, capstan form T e^(-+mu theta) (direction-dependent, exponential)"
    params = (Param("mu_wrap", "-", 0.0, 1.5, 0.3),)
    mjcf = False
    screened = False               # screens as its linear form (the same regressor): tried in form selection

    def install(self, plan, location, p):
        plan.tendon_wrap[plan.exotendons.index(location)] += p["mu_wrap"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        return LIBRARY["tendon_friction"].regressors(ctx, location, shape)

    def curve(self, p, grid, model, location):
        return -np.expm1(-p["mu_wrap"]) * grid        # the friction force while the motor pulls, N

    def curve_axis(self, visited, location):
        return _span(visited[f"T_{location}"])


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
        plan.slack_N[plan.exotendons.index(location)] += p["slack_N"]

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
        return _span(visited[f"T_{location}"])


class CableSlackSmooth(Effect):
    """Slack taken up gradually: the cable straightens and its sheath's return spring stiffens as the
    tension rises, so the finger feels T - T1 (1 - e^(-T/T1)) (T^2 / 2 T1 at first, T - T1 once taut)
    instead of the dead zone max(T - T0, 0) of ``cable_slack``, of which this is a smooth form."""
    name = "cable_slack_smooth"
    family = "cable_slack"
    kind = "exotendon"
    description = "exotendon slack taken up gradually: T - T1 (1 - exp(-T/T1))"
    params = (Param("slack_N", "N", 0.0, 3.0, 0.3, shape=True),)
    mjcf = False
    screened = False

    def install(self, plan, location, p):
        plan.slack_smooth_N[plan.exotendons.index(location)] += p["slack_N"]

    def offset(self, ctx: ScreenInputs, location, shape):
        i = ctx.exotendons.index(location)
        lost = lost_to_slack_N(ctx.tension[:, i], 0.0, shape["slack_N"])
        return lost[:, None] * ctx.tendon_jac[:, i]

    def regressors(self, ctx: ScreenInputs, location, shape):
        return np.zeros((0, len(ctx.qpos), ctx.model.nv))

    def curve(self, p, grid, model, location):
        return grid - lost_to_slack_N(grid, 0.0, p["slack_N"])

    def curve_axis(self, visited, location):
        return _span(visited[f"T_{location}"])


class ActuatorInertia(Effect):
    """Reflected inertia of the device's drive at a joint (MJCF ``armature``, kg m^2)."""
    name = "actuator_inertia"
    kind = "joint"
    description = "reflected actuator inertia (armature)"
    params = (Param("inertia_kgm2", "kg m^2", 0.0, 1e-3, 2e-5),)

    def install(self, plan, location, p):
        plan.model.dof_armature[_dof(plan.model, location)] += p["inertia_kgm2"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        out = np.zeros((1, len(ctx.qpos), m.nv))
        out[0, :, _dof(m, location)] = -ctx.qacc[:, _dof(m, location)]
        return out

    def curve(self, p, grid, model, location):
        return -p["inertia_kgm2"] * grid

    def curve_axis(self, visited, location):
        return _span(visited[f"a_{location}"])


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
        out = np.zeros((1, len(ctx.qpos), m.nv))
        out[0, :, _dof(m, location)] = -(ctx.qpos[:, _qadr(m, location)] - m.qpos_spring[_qadr(m, location)])
        return out

    def curve(self, p, grid, model, location):
        return -p["k_Nm_per_rad"] * (grid - model.qpos_spring[_qadr(model, location)])

    def curve_axis(self, visited, location):
        return _span(visited[f"q_{location}"])


class InterfaceComplianceDeadband(Effect):
    """A loose strap: the link turns freely within +-delta of its rest angle q_s before the cuff's
    torsional stiffness k takes up the load (free play, then the linear strap),

        tau(q) = -k sign(q - q_s) max(|q - q_s| - delta, 0),

    a form of ``interface_compliance`` (delta = 0 is that form). Acts as a joint moment each step."""
    name = "interface_compliance_deadband"
    family = "interface_compliance"
    kind = "exo_joint"
    description = "strap free play +-delta, then torsional stiffness"
    params = (Param("k_Nm_per_rad", "N m/rad", 0.0, 0.2, 0.01), Param("play_rad", "rad", 0.0, 0.3, 0.05, shape=True))
    mjcf = False
    screened = False
    nested_start = {"play_rad": 0.0}

    def install(self, plan, location, p):
        m = plan.model
        plan.db_dof.append(_dof(m, location))
        plan.db_qadr.append(_qadr(m, location))
        plan.db_rest.append(float(m.qpos_spring[_qadr(m, location)]))
        plan.db_k.append(p["k_Nm_per_rad"])
        plan.db_play.append(p["play_rad"])

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        x = ctx.qpos[:, _qadr(m, location)] - m.qpos_spring[_qadr(m, location)]
        out = np.zeros((1, len(x), m.nv))
        out[0, :, _dof(m, location)] = -dead_band(x, shape["play_rad"])
        return out

    def curve(self, p, grid, model, location):
        return -p["k_Nm_per_rad"] * dead_band(grid - model.qpos_spring[_qadr(model, location)], p["play_rad"])

    def curve_axis(self, visited, location):
        return _span(visited[f"q_{location}"])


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
        m.qpos_spring[_qadr(m, location)] += p["delta_rad"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        m = ctx.model
        out = np.zeros((1, len(ctx.qpos), m.nv))
        out[0, :, _dof(m, location)] = m.jnt_stiffness[named(m).joint(location)]
        return out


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


def _com_direction(model: mujoco.MjModel, body: int) -> np.ndarray:
    """Unit vector from a body's origin (its joint) to its centre of mass (x where they coincide)."""
    r = np.array(model.body_ipos[body])
    n = np.linalg.norm(r)
    return r / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


class SegmentMassCom(Effect):
    """A segment's mass distribution off in two ways: its mass (and inertia about its centre of mass)
    scaled by s, and its centre of mass moved by d along the line from the body's joint to the nominal
    centre of mass (an added device part sitting distally: d > 0). A form of ``segment_mass`` (d = 0 is
    that form); the gravitational moment scales by s (r + d) / r, the inertia about the joint by more
    than the mass. Its curve is that first-moment change, s (r + d) / r - 1."""
    name = "segment_mass_com"
    family = "segment_mass"
    kind = "body"
    description = "mass scale and centre-of-mass shift of a body"
    params = (Param("scale", "-", 0.2, 10.0, 1.5), Param("com_shift_m", "m", -0.01, 0.01, 0.002))
    screened = False
    nested_start = {"com_shift_m": 0.0}
    tau_by_edit = True

    def install(self, plan, location, p):
        m = plan.model
        b = m.body(location).id
        m.body_mass[b] *= p["scale"]
        m.body_inertia[b] *= p["scale"]
        m.body_ipos[b] += p["com_shift_m"] * _com_direction(m, b)

    def curve(self, p, grid, model, location):
        r = float(np.linalg.norm(model.body_ipos[model.body(location).id]))
        return np.full_like(grid, p["scale"] * (r + p["com_shift_m"]) / max(r, 1e-9) - 1.0)

    def curve_axis(self, visited, location):
        return np.zeros(1)


class SensorOffset(ConstantEffect):
    """A constant offset of an angle sensor (encoder zero), rad; the physics is unchanged."""
    name = "sensor_offset"
    kind = "channel"
    description = "angle sensor zero offset"
    params = (Param("offset_rad", "rad", -0.3, 0.3, 0.03),)
    curve_param = "offset_rad"

    def install(self, plan, location, p):
        plan.sensor_offset_rad[location] = plan.sensor_offset_rad.get(location, 0.0) + p["offset_rad"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        return ctx.angle_sensitivity(location)[None]    # measured q = true q + offset: r ~ dF/dq offset


class SensorOffsetGain(Effect):
    """A linear calibration error of an angle sensor: q_measured = (1 + g) q + b (offset b, rad, and a
    gain error g, e.g. a wrong encoder resolution or potentiometer span); the physics is unchanged.
    A form of ``sensor_offset`` (g = 0 is that form). Its curve is the reading's error b + g q."""
    name = "sensor_offset_gain"
    family = "sensor_offset"
    kind = "channel"
    description = "angle sensor offset and gain error"
    params = (Param("offset_rad", "rad", -0.3, 0.3, 0.03), Param("gain", "-", -0.3, 0.3, 0.05))
    screened = False
    nested_start = {"gain": 0.0}

    def install(self, plan, location, p):
        plan.sensor_offset_rad[location] = plan.sensor_offset_rad.get(location, 0.0) + p["offset_rad"]
        plan.sensor_gain[location] = plan.sensor_gain.get(location, 0.0) + p["gain"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        sensitivity = ctx.angle_sensitivity(location)
        q = ctx.qpos[:, _qadr(ctx.model, location)]
        return np.stack([sensitivity, sensitivity * q[:, None]])   # the reading's error b + g q ~ dF/dq (b + g q)

    def curve(self, p, grid, model, location):
        return p["offset_rad"] + p["gain"] * grid

    def curve_axis(self, visited, location):
        return _span(visited[f"q_{location}"])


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


class PassiveMuscleShift(Effect):
    """A muscle's passive force-length curve moved along the length axis by delta (in optimal fibre
    lengths; delta > 0: the passive force sets in earlier, as for a shortened slack length or a mild
    contracture) and scaled by s: f = s f_p(L + delta). A form of ``passive_muscle_scale`` (delta = 0 is
    that form). MuJoCo: the bias parameters' operating range [L_lo, L_hi] moved by delta (the active
    force-length curve, from the gain parameters, is unchanged)."""
    name = "passive_muscle_shift"
    family = "passive_muscle_scale"
    kind = "muscle"
    description = "scale and length shift of a muscle's passive force"
    params = (Param("scale", "-", 0.0, 10.0, 2.0), Param("shift", "L_opt", -0.3, 0.3, 0.05))
    screened = False
    nested_start = {"shift": 0.0}
    tau_by_edit = True

    def install(self, plan, location, p):
        m = plan.model
        a = named(m).actuator(location)
        m.actuator_biasprm[a, 7] *= p["scale"]
        m.actuator_biasprm[a, 0:2] += p["shift"]

    def curve(self, p, grid, model, location):
        prm = model.actuator_biasprm[named(model).actuator(location)]
        return p["scale"] * passive_force_length(prm, grid + p["shift"]) - passive_force_length(prm, grid)

    def curve_axis(self, visited, location):
        return np.linspace(0.75, 1.6, 35)



LIBRARY: dict[str, Effect] = {e.name: e for e in (
    NonlinearPassiveStiffness(), NonlinearPassiveStiffnessCubic(), JointDamping(), CoulombFriction(),
    CoulombFrictionStribeck(),
    TendonFriction(), TendonFrictionCapstan(),
    ActuatorInertia(), InterfaceCompliance(), InterfaceComplianceDeadband(), JointOffset(), SegmentMass(),
    SegmentMassCom(), SensorOffset(), SensorOffsetGain(), CableSlack(), CableSlackSmooth(),
    PassiveMuscleScale(), PassiveMuscleShift())}


def family_of(name: str) -> str:
    """The effect an effect's form belongs to (``tendon_friction_capstan`` -> ``tendon_friction``)."""
    return getattr(LIBRARY[name], "family", name)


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
    """A copy of ``model`` with ``effects`` installed (the nominal model is not touched)."""
    plan = Plan(model=_copy(model), exotendons=list(exotendons))
    for inst in effects:
        effect = inst.effect
        params = effect.defaults() | inst.parameters
        effect.install(plan, inst.location, params)
    if effects:
        mujoco.mj_setConst(plan.model, mujoco.MjData(plan.model))   # invweights (limit softness) as compiled
    return plan


def _copy(model: mujoco.MjModel) -> mujoco.MjModel:
    return copy.copy(model)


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
