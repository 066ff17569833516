"""What the CMC loop calls on a device in the loop (the pattern of dm_control's ``before_step`` /
``after_step``): a typed protocol, a null object for trials without a device, and the hook that runs a
:class:`fingerexo_cli.control.DeviceController` at its own rate.

The loop calls, in order: ``start`` once (QP columns and activations held for the initial equilibrium,
or ``None``);
per control interval ``pin`` (the device's QP columns fixed in the bounds), ``command`` (after the QP:
the device's actuators follow the device, not the QP), and ``before_substep`` before every simulation
step; ``record`` at the end (logs into the trajectory's extras).

Passive effects of an augmented model (``fingerexo diagnose``) are the other hook: they act inside
MuJoCo's passive-force callback (:class:`fingerexo_cli.model.augment.PassiveEffects`), installed for
the duration of the loop.
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np

from fingerexo_cli.control import SensorReadings
from fingerexo_cli.errors import SpecError
from fingerexo_cli.model.build import BuiltModel
from fingerexo_cli.names import EXO_JOINT_OF, FINGER_JOINTS
from fingerexo_cli.sim.cmc.activation import ActivationDynamics
from fingerexo_cli.sim.cmc.dynamics import Linearizer
from fingerexo_cli.sim.reference import Reference


class DeviceHook(Protocol):
    """A device acting on the patient inside the CMC loop. ``acts_each_step``: whether
    :meth:`before_substep` does anything (else the loop runs an interval's steps in one MuJoCo call)."""

    acts_each_step: bool

    def start(self, data: mujoco.MjData, lin: Linearizer) -> tuple[np.ndarray, np.ndarray] | None: ...
    def pin(self, a_lo: np.ndarray, a_hi: np.ndarray, dyn: ActivationDynamics, a0: np.ndarray) -> None: ...
    def command(self, data: mujoco.MjData) -> None: ...
    def before_substep(self, data: mujoco.MjData, lin: Linearizer) -> None: ...
    def record(self, extras: dict[str, np.ndarray]) -> None: ...


class NoDevice:
    """No device in the loop: the CMC drives every actuator (the paper's setting)."""

    acts_each_step = False

    def start(self, data: mujoco.MjData, lin: Linearizer) -> None:
        return None

    def pin(self, a_lo: np.ndarray, a_hi: np.ndarray, dyn: ActivationDynamics, a0: np.ndarray) -> None:
        pass

    def command(self, data: mujoco.MjData) -> None:
        pass

    def before_substep(self, data: mujoco.MjData, lin: Linearizer) -> None:
        pass

    def record(self, extras: dict[str, np.ndarray]) -> None:
        pass


class ControllerInLoop:
    """Runs a :class:`fingerexo_cli.control.DeviceController` at its own rate inside the CMC loop, on the
    simulation's own steps: every ``1 / rate_hz`` it reads the sensors and commands the exotendons, whose
    tension then follows through the actuator's own activation dynamics in MuJoCo (the motor's lag, 10 ms
    in the shipped model). The command is held between updates; a rate above 1 / timestep updates every
    step.

    To the patient's CMC the device is a known input: each interval the exotendons enter the QP fixed at
    the mean activation they reach over the interval under the current command (inverted by nothing: the
    QP solves only the muscles' share of what is left).

    Sensors: the exotendon tensions (one step old) and, per finger joint, an angle and its velocity. With
    ``angle_sensor = "encoder"`` (default) these are the exoskeleton's joint encoders
    theta_j = q_j + q_exo_j - q_exo_(j-1) (the exo's own joint between links j-1 and j; q_exo = 0 for a
    model without exoskeleton joints), which differ from the finger's angles by the links' rocking on
    their straps; with ``"finger"`` the finger joint angles themselves (a calibrated estimate, e.g. an
    instrumented glove). The device's moment arms R (finger joints x exotendons) are read from the model
    at the initial pose (pulleys: constant)."""

    acts_each_step = True

    def __init__(self, built: BuiltModel, data: mujoco.MjData, device, reference: Reference, interval: float):
        m = built.model
        self.built, self.device, self.reference = built, device, reference
        self.joints = [j for j in FINGER_JOINTS if j in built.joint_names]
        self.exo = [EXO_JOINT_OF[j] if EXO_JOINT_OF[j] in built.joint_names else None for j in self.joints]
        self.ids = np.asarray(built.exotendon_ids, dtype=int)
        self.x_pos = np.array([int(np.where(built.muscle_ids == i)[0][0]) for i in self.ids], dtype=int)
        self.ref_index = np.array([reference.joints.index(j) for j in self.joints])
        self.qadr = np.array([built.joint_qpos(j) for j in self.joints], dtype=int)
        self.dofs = np.array([built.joint_dof(j) for j in self.joints], dtype=int)
        self.sensor = getattr(device, "angle_sensor", "encoder")
        if self.sensor not in ("encoder", "finger"):
            raise SpecError(f"device.angle_sensor: {self.sensor!r} is not 'encoder' or 'finger'")
        moment = np.zeros((m.nu, m.nv))
        mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                                data.moment_colind)
        device.moment_arm_m = -moment[np.ix_(self.ids, self.dofs)].T
        device.reset()
        self.timestep = float(m.opt.timestep)
        self.period = max(1, int(round(1.0 / (device.rate_hz * self.timestep))))   # simulation steps
        self.dt = self.period * self.timestep
        self._steps = 0
        self.target = np.zeros(len(self.ids))          # commanded activation of each exotendon
        self.passive_N = np.zeros(len(self.ids))       # each exotendon's tension at zero activation
        self.tension_log: list[np.ndarray] = []
        self.time_log: list[float] = []

    def sensors(self, t: float, data: mujoco.MjData) -> SensorReadings:
        q, w = data.qpos[self.qadr], data.qvel[self.dofs]
        if self.sensor == "encoder":
            qe = np.array([data.qpos[self.built.joint_qpos(e)] if e else 0.0 for e in self.exo])
            we = np.array([data.qvel[self.built.joint_dof(e)] if e else 0.0 for e in self.exo])
            angle = q + qe - np.r_[0.0, qe[:-1]]
            velocity = w + we - np.r_[0.0, we[:-1]]
        else:
            angle, velocity = q.copy(), w.copy()
        ref_q, ref_w, _ = self.reference.evaluate(t)
        tension = -data.actuator_force[self.ids]
        return SensorReadings(t, angle, velocity, tension, ref_q[self.ref_index], ref_w[self.ref_index],
                              self.passive_N.copy())

    def start(self, data: mujoco.MjData, lin: Linearizer) -> tuple[np.ndarray, np.ndarray]:
        """The first update (t = 0, before the initial equilibrium): the exotendons' QP columns and
        their commanded activations."""
        lin.linearize(data)
        self.update(0.0, data, lin)
        return self.x_pos, self.target

    def update(self, t: float, data: mujoco.MjData, lin: Linearizer) -> None:
        """The command: the activation whose active force adds to the cable's passive force (its
        pretension, MuJoCo's muscle force at zero activation at the last linearisation) to make the
        controller's tension, ``a = (T - T_passive) / T_per_unit``."""
        self.passive_N[:] = np.maximum(-lin.force_at_zero[self.ids], 0.0)
        tension = self.device.tensions(self.sensors(t, data), self.dt)
        self.tension_log.append(tension)
        self.time_log.append(float(t))
        per_unit = -lin.force_per_unit[self.ids]
        self.target = np.clip((tension - self.passive_N) / np.maximum(per_unit, 1e-9), 0.0, 1.0)

    def command(self, data: mujoco.MjData) -> None:
        data.ctrl[self.ids] = self.target

    def before_substep(self, data: mujoco.MjData, lin: Linearizer) -> None:
        """Before each simulation step (after ``mj_step1``): update at the device's rate, then command."""
        if self._steps > 0 and self._steps % self.period == 0:
            self.update(float(data.time), data, lin)
        self._steps += 1
        self.command(data)

    def pin(self, a_lo: np.ndarray, a_hi: np.ndarray, dyn: ActivationDynamics, a0: np.ndarray) -> None:
        """The exotendons' QP columns fixed at their mean activation over the coming interval under the
        current command (MuJoCo's own activation dynamics), so the QP resolves only the muscles' share."""
        u = a0.copy()
        u[self.x_pos] = self.target
        a_end = dyn.final_activation(a0, u)
        a_lo[self.x_pos] = a_hi[self.x_pos] = 0.5 * (a0[self.x_pos] + a_end[self.x_pos])

    def record(self, extras: dict[str, np.ndarray]) -> None:
        """The device's logs into the trajectory's extras."""
        extras["device_tension_N"] = np.array(self.tension_log) if self.tension_log else np.zeros((0, 0))
        extras["device_torque_Nm"] = np.array(self.device.history) if self.device.history else np.zeros((0, 0))
        extras["device_time_s"] = np.array(self.time_log)
        stiffness = getattr(self.device, "stiffness_history", None)
        if stiffness:
            extras["device_stiffness_Nm_per_rad"] = np.array(stiffness)
