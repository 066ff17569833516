"""One small class per device controller. Each maps sensor readings to joint torques, and the
torques to non-negative exotendon tensions through the device's pulley moment arms:

    tau = R T,  T >= T_min     (R: joints x exotendons, constant pulley radii; NNLS)

* ``position``: PID on the exoskeleton joint angles (zero steady-state error by the integral term);
* ``impedance``: stiffness and damping about the reference, tau = K (theta_ref - theta) + B (w_ref - w);
* ``torque``: a commanded joint torque profile (a constant assistive torque per joint), closed on the
  measured tension by a PI loop;
* ``assist_as_needed``: impedance whose stiffness adapts as in Emken et al. 2007,
  K <- f K + g |e| per 10 ms (forgetting factor f < 1: assistance decays while the patient tracks
  well and grows with error), with the damping scaled with sqrt(K). f and g are given per 10 ms and
  applied as f^(dt/10 ms) and g dt/10 ms, so the adaptation does not depend on the update rate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

ADAPTATION_PERIOD_S = 0.01   # the period f and g of the assist-as-needed law are given for


@dataclass
class SensorReadings:
    time_s: float
    angle_rad: np.ndarray        # exoskeleton joint encoders (one per finger joint)
    velocity_rad_s: np.ndarray
    tension_N: np.ndarray        # exotendon tension sensors
    ref_angle_rad: np.ndarray
    ref_velocity_rad_s: np.ndarray
    floor_tension_N: np.ndarray | None = None   # what each cable carries with its motor off (its pretension)


class DeviceController(ABC):
    """Base: subclasses implement :meth:`torque`. ``moment_arm_m`` (joints x exotendons) is set by the
    loop from the model (flexion positive)."""

    name = "base"

    def __init__(self, rate_hz: float = 100.0, min_tension_N: float = 0.5, max_tension_N: float = 60.0,
                 angle_sensor: str = "encoder"):
        self.rate_hz = float(rate_hz)
        self.angle_sensor = angle_sensor
        self.min_tension_N = float(min_tension_N)
        self.max_tension_N = float(max_tension_N)
        self.moment_arm_m = np.zeros((0, 0))
        self.history: list[np.ndarray] = []

    def reset(self) -> None:
        self.history = []

    @abstractmethod
    def torque(self, s: SensorReadings, dt: float) -> np.ndarray:
        """Joint torques (N m, flexion positive) the device should apply."""

    def tensions(self, s: SensorReadings, dt: float) -> np.ndarray:
        """T = T_floor + argmin_{x >= 0} |R x - (tau - R T_floor)|: the torque asked for, from cables that
        cannot go below ``min_tension_N`` nor below their pretension (``s.floor_tension_N``), whose torque
        the other cables then balance (a cable drive's preload is the device's own load, not an assist)."""
        tau = self.torque(s, dt)
        self.history.append(tau)
        floor = np.full(self.moment_arm_m.shape[1], self.min_tension_N)
        if s.floor_tension_N is not None:
            floor = np.maximum(floor, s.floor_tension_N)
        extra, _ = nnls(self.moment_arm_m, tau - self.moment_arm_m @ floor)
        return np.clip(floor + extra, self.min_tension_N, self.max_tension_N)


class PositionController(DeviceController):
    name = "position"

    def __init__(self, kp: float = 0.5, ki: float = 2.0, kd: float = 0.01, **kw):
        super().__init__(**kw)
        self.kp, self.ki, self.kd = kp, ki, kd
        self._integral = None

    def reset(self):
        super().reset()
        self._integral = None

    def torque(self, s, dt):
        error = s.ref_angle_rad - s.angle_rad
        self._integral = error * dt if self._integral is None else self._integral + error * dt
        return self.kp * error + self.ki * self._integral + self.kd * (s.ref_velocity_rad_s - s.velocity_rad_s)


class ImpedanceController(DeviceController):
    name = "impedance"

    def __init__(self, stiffness_Nm_per_rad: float = 0.2, damping_Nms_per_rad: float = 0.005, **kw):
        super().__init__(**kw)
        self.stiffness, self.damping = stiffness_Nm_per_rad, damping_Nms_per_rad

    def torque(self, s, dt):
        return (self.stiffness * (s.ref_angle_rad - s.angle_rad)
                + self.damping * (s.ref_velocity_rad_s - s.velocity_rad_s))


class TorqueController(DeviceController):
    name = "torque"

    def __init__(self, torque_Nm: tuple[float, ...] = (0.0, 0.0, 0.0), ki: float = 20.0, **kw):
        super().__init__(**kw)
        self.torque_Nm = np.asarray(torque_Nm, dtype=float)
        self.ki = ki
        self._correction = None

    def reset(self):
        super().reset()
        self._correction = None

    def torque(self, s, dt):
        return self.torque_Nm

    def tensions(self, s, dt):
        target = super().tensions(s, dt)
        if self._correction is None:
            self._correction = np.zeros_like(target)
        self._correction += self.ki * dt * (target - s.tension_N)
        return np.clip(target + self._correction, self.min_tension_N, self.max_tension_N)


class AssistAsNeededController(ImpedanceController):
    name = "assist_as_needed"

    def __init__(self, stiffness_Nm_per_rad: float = 0.05, forgetting: float = 0.98, gain: float = 0.5,
                 max_stiffness_Nm_per_rad: float = 2.0, **kw):
        super().__init__(stiffness_Nm_per_rad=stiffness_Nm_per_rad, **kw)
        self.initial_stiffness = stiffness_Nm_per_rad
        self.forgetting, self.gain, self.max_stiffness = forgetting, gain, max_stiffness_Nm_per_rad
        self.stiffness_history: list[np.ndarray] = []

    def reset(self):
        super().reset()
        self.stiffness = float(self.initial_stiffness)    # one per joint from the first update on
        self.stiffness_history = []

    def torque(self, s, dt):
        if np.ndim(self.stiffness) == 0:
            self.stiffness = np.full(len(s.angle_rad), self.stiffness)
        error = s.ref_angle_rad - s.angle_rad
        steps = dt / ADAPTATION_PERIOD_S
        self.stiffness = np.clip(self.forgetting ** steps * self.stiffness + self.gain * steps * np.abs(error),
                                 0.0, self.max_stiffness)
        self.stiffness_history.append(self.stiffness.copy())
        damping = self.damping * np.sqrt(self.stiffness / max(self.initial_stiffness, 1e-9))
        return self.stiffness * error + damping * (s.ref_velocity_rad_s - s.velocity_rad_s)


CONTROLLERS = {cls.name: cls for cls in (PositionController, ImpedanceController, TorqueController,
                                         AssistAsNeededController)}
