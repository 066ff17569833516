"""What a set of effects does to a nominal model (:class:`Plan`): the edited MuJoCo model, and each
effect's per-step state in its own object — the nonlinear joint moments of the angles, the joint
friction and damping set from the speeds, the exotendons' losses and the sensors' calibration — in
the arrays the replay loop and MuJoCo's passive-force callback read.

An effect acts in one or more of four ways:

* an edit of the MuJoCo model (MJCF-expressible: damping, frictionloss, armature, springref, stiffness,
  body mass, muscle passive force);
* a generalised force computed each physics step from the state (nonlinear joint moments);
* a change of the exotendon force transmitted to the finger (friction, slack);
* a change of what the sensors read (offset, gain).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Protocol, Union

import mujoco
import numpy as np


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


# --- joint moments of the angles (added to the generalised force each step) ----------------------

@dataclass(frozen=True)
class DoubleExponentialMoment:
    """k_ext e^(-(q - q_lo)/w) - k_flex e^((q - q_hi)/w) at one dof (``nonlinear_passive_stiffness``)."""
    dof: int
    qadr: int
    lo_rad: float
    hi_rad: float
    k_ext_Nm: float
    k_flex_Nm: float
    width_rad: float


@dataclass(frozen=True)
class CubicMoment:
    """-k3 (q - q_s)^3 at one dof (``nonlinear_passive_stiffness_cubic``)."""
    dof: int
    qadr: int
    rest_rad: float
    k3_Nm_per_rad3: float


@dataclass(frozen=True)
class DeadBandMoment:
    """-k sign(q - q_s) max(|q - q_s| - delta, 0) at one dof (``interface_compliance_deadband``)."""
    dof: int
    qadr: int
    rest_rad: float
    k_Nm_per_rad: float
    play_rad: float


# --- joint friction and damping of the speeds (a dof value MuJoCo reads, set each step) ------------

@dataclass(frozen=True)
class PowerLawDamping:
    """tau = -c sign(v) |v|^n at one dof, as a dof damping c |v|^(n-1) on top of ``base_Nms``."""
    dof: int
    base_Nms: float
    c: float
    exponent: float


@dataclass(frozen=True)
class StribeckFriction:
    """A dof's frictionloss f_c + (f_s - f_c) e^-(v/v_s)^2 on top of ``base_Nm``."""
    dof: int
    base_Nm: float
    coulomb_Nm: float
    static_Nm: float
    speed_rad_s: float


def _columns(terms: list, names: tuple[str, ...], ints: tuple[str, ...] = ("dof", "qadr")) -> list[np.ndarray]:
    return [np.array([getattr(t, n) for t in terms], dtype=int if n in ints else float) for n in names]


@dataclass
class CableLosses:
    """Per exotendon: friction along its sheath (linear mu T and the capstan form's mu x wrap angle) and
    the tension its slack takes up (at once, T0, and gradually, T1)."""
    mu: np.ndarray
    wrap: np.ndarray
    slack_N: np.ndarray
    slack_smooth_N: np.ndarray

    @classmethod
    def none(cls, n: int) -> "CableLosses":
        return cls(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))

    @property
    def rub(self) -> bool:
        return bool(np.any(self.mu) or np.any(self.wrap))

    @property
    def slack(self) -> bool:
        return bool(np.any(self.slack_N) or np.any(self.slack_smooth_N))

    def lost_N(self, tension_N: np.ndarray) -> np.ndarray:
        """Tension taken up by the exotendons' slack for measured tensions (exotendons x samples or a vector)."""
        shape = (-1,) + (1,) * (np.ndim(tension_N) - 1)
        return lost_to_slack_N(tension_N, self.slack_N.reshape(shape), self.slack_smooth_N.reshape(shape))

    def transmitted(self, tension_N: np.ndarray) -> np.ndarray:
        """Tension reaching the finger for measured tensions (exotendons x samples or a vector)."""
        return tension_N - self.lost_N(tension_N)

    def friction_N(self, tension_N: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
        """Friction force (>= 0, opposing the sliding) on each exotendon for its motor-side tension and
        its sliding speed (+: lengthening, away from the motor): the linear form mu T, plus the capstan
        form T (1 - e^-a) while the motor reels the cable in and T (e^a - 1) while the finger draws it
        out (a = mu x wrap angle; Euler-Eytelwein: the tension at the finger is T e^-+a). Both reduce to
        a T for small a."""
        reeled_in, drawn_out = self.friction_factors()
        return tension_N * np.where(speed_m_s < 0.0, reeled_in, drawn_out)

    def friction_factors(self) -> tuple[np.ndarray, np.ndarray]:
        """Friction per newton of motor-side tension (:meth:`friction_N`) while the motor reels each
        exotendon in, mu + 1 - e^-a, and while the finger draws it out, mu + e^a - 1."""
        a = self.wrap
        return self.mu + -np.expm1(-a), self.mu + np.expm1(a)


@dataclass
class SensorCalibration:
    """Per angle channel: measured q = (1 + g) q + offset (the physics is unchanged)."""
    offset_rad: dict[str, float] = field(default_factory=dict)
    gain: dict[str, float] = field(default_factory=dict)

    def to_sensor(self, joint: str, q: np.ndarray) -> np.ndarray:
        """What the angle sensor of ``joint`` reads for the true angle ``q``."""
        return (1.0 + self.gain.get(joint, 0.0)) * q + self.offset_rad.get(joint, 0.0)

    def from_sensor(self, joint: str, reading: np.ndarray) -> np.ndarray:
        """The true angle of ``joint`` for its sensor's ``reading``."""
        return (reading - self.offset_rad.get(joint, 0.0)) / (1.0 + self.gain.get(joint, 0.0))


@dataclass
class Plan:
    """Everything a set of effects does to a nominal model, in the objects the replay loop reads."""
    model: mujoco.MjModel
    exotendons: list[str]
    exponential_moments: list[DoubleExponentialMoment] = field(default_factory=list)
    cubic_moments: list[CubicMoment] = field(default_factory=list)
    dead_band_moments: list[DeadBandMoment] = field(default_factory=list)
    power_damping: list[PowerLawDamping] = field(default_factory=list)
    stribeck: list[StribeckFriction] = field(default_factory=list)
    cables: CableLosses = None
    sensors: SensorCalibration = field(default_factory=SensorCalibration)
    _moments: list | None = field(default=None, repr=False)
    _stribeck_columns: list | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.cables is None:
            self.cables = CableLosses.none(len(self.exotendons))

    @property
    def per_step(self) -> bool:
        """Whether an effect acts on the state each step (a replay cannot be one rollout)."""
        return bool(self.exponential_moments or self.cubic_moments or self.dead_band_moments or self.power_damping
                    or self.stribeck or self.cables.rub)

    @property
    def has_passive_moments(self) -> bool:
        return bool(self.exponential_moments or self.cubic_moments or self.dead_band_moments)

    def add_passive_moments(self, qpos: np.ndarray, qfrc: np.ndarray) -> None:
        """Add the nonlinear passive joint moments (double-exponential, cubic and dead-band forms) at
        ``qpos`` to the generalised force ``qfrc`` (in place)."""
        if self._moments is None:       # (the effects are installed before the first step)
            self._moments = (
                _columns(self.exponential_moments, ("dof", "qadr", "lo_rad", "hi_rad", "k_ext_Nm", "k_flex_Nm",
                                                   "width_rad"))
                + _columns(self.cubic_moments, ("dof", "qadr", "rest_rad", "k3_Nm_per_rad3"))
                + _columns(self.dead_band_moments, ("dof", "qadr", "rest_rad", "k_Nm_per_rad", "play_rad")))
        (nl_dof, nl_qadr, lo, hi, k_ext, k_flex, width, cu_dof, cu_qadr, rest, k3,
         db_dof, db_qadr, db_rest, db_k, db_play) = self._moments
        if nl_dof.size:
            q = qpos[nl_qadr]
            qfrc[nl_dof] += k_ext * np.exp(-(q - lo) / width) - k_flex * np.exp((q - hi) / width)
        if cu_dof.size:
            qfrc[cu_dof] -= k3 * (qpos[cu_qadr] - rest) ** 3
        if db_dof.size:
            qfrc[db_dof] -= db_k * dead_band(qpos[db_qadr] - db_rest, db_play)

    def power_damping_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The power-law damping terms as arrays: dof, base damping, c, exponent n."""
        dof, base, c, n = _columns(self.power_damping, ("dof", "base_Nms", "c", "exponent"))
        return dof, base, c, n

    @property
    def stribeck_dofs(self) -> np.ndarray:
        return np.array([t.dof for t in self.stribeck], dtype=int)

    def stribeck_frictionloss(self, speed: np.ndarray) -> np.ndarray:
        """The friction level of the Stribeck dofs at joint speeds ``speed``: f_c + (f_s - f_c) e^-(v/v_s)^2
        on top of the dof's own frictionloss (the breakaway level f_s at rest, f_c when sliding fast)."""
        if self._stribeck_columns is None:      # (read every step of a replay: built once)
            self._stribeck_columns = _columns(self.stribeck, ("base_Nm", "coulomb_Nm", "static_Nm", "speed_rad_s"))
        base, c, st, vs = self._stribeck_columns
        return base + c + (st - c) * np.exp(-(speed / vs) ** 2)


class Installable(Protocol):
    """What :func:`build_plan` needs of an effect."""

    def install(self, plan: Plan, location: str, p: dict[str, float]) -> None: ...


def build_plan(model: mujoco.MjModel, exotendons: list[str],
               installs: list[tuple[Installable, str, dict[str, float]]]) -> Plan:
    """A copy of ``model`` with each (effect, location, parameters) installed (the nominal model is not
    touched); the limits' softness (invweights) recomputed as compiled."""
    plan = Plan(model=copy.copy(model), exotendons=list(exotendons))
    for effect, location, params in installs:
        effect.install(plan, location, params)
    if installs:
        mujoco.mj_setConst(plan.model, mujoco.MjData(plan.model))
    return plan


PassiveMoment = Union[DoubleExponentialMoment, CubicMoment, DeadBandMoment]
