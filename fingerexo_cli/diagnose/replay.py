"""Replay: simulate a model driven by a measured trial's inputs and compare its outputs.

From the trial's first sample, at rest (measured angles, zero velocity, activations equal to the first
excitations), each physics step applies the measured tensions along their exotendons' paths as
generalised forces (Q = -J_t^T T, J_t the tendon Jacobian; the exotendon actuators themselves stay off)
and the measured excitations to the muscles, both interpolated linearly between samples. The outputs
are the joint angles at the sample times.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from fingerexo_cli.diagnose.measured import MeasuredTrial


@dataclass
class Replay:
    time_s: np.ndarray
    angle_rad: dict[str, np.ndarray]

    def residual(self, trial: MeasuredTrial) -> dict[str, np.ndarray]:
        """measured - simulated, per output channel present in both."""
        return {j: trial.angle_rad[j] - self.angle_rad[j] for j in trial.angle_rad if j in self.angle_rad}

    def rms(self, trial: MeasuredTrial) -> dict[str, float]:
        return {j: float(np.sqrt(np.mean(r**2))) for j, r in self.residual(trial).items()}


def replay(model: mujoco.MjModel, trial: MeasuredTrial, exotendons: list[str],
           outputs: list[str] | None = None) -> Replay:
    data = mujoco.MjData(model)
    joints = outputs or [model.joint(i).name for i in range(model.njnt)]
    qadr = {j: int(model.jnt_qposadr[model.joint(j).id]) for j in joints}
    for joint, values in trial.angle_rad.items():
        data.qpos[model.jnt_qposadr[model.joint(joint).id]] = values[0]
    tendon = np.array([model.actuator_trnid[model.actuator(e).id, 0] for e in trial.tension_N], dtype=int)
    exo_ids = [model.actuator(e).id for e in exotendons if e in {model.actuator(i).name for i in range(model.nu)}]
    muscle_ids = np.array([model.actuator(m).id for m in trial.excitation], dtype=int)
    tensions = np.array(list(trial.tension_N.values()))                 # (n_exo, n_samples)
    excitations = np.array(list(trial.excitation.values())) if trial.excitation else np.zeros((0, len(trial.time_s)))
    t0 = trial.time_s[0]
    if muscle_ids.size:
        act = model.actuator_actadr[muscle_ids]
        has = act >= 0
        data.act[act[has]] = excitations[has, 0]
    data.ctrl[exo_ids] = 0.0
    mujoco.mj_forward(model, data)
    jac = np.zeros((model.ntendon, model.nv))
    n_steps = int(np.ceil((trial.time_s[-1] - t0) / model.opt.timestep)) + 1
    sim_t = np.zeros(n_steps)
    sim_q = np.zeros((n_steps, len(joints)))
    columns = [qadr[j] for j in joints]
    for k in range(n_steps):
        t = t0 + k * model.opt.timestep
        sim_t[k] = t
        mujoco.mj_step1(model, data)
        sim_q[k] = data.qpos[columns]
        mujoco.mju_sparse2dense(jac, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
        tension_now = np.array([np.interp(t, trial.time_s, row) for row in tensions])
        data.qfrc_applied[:] = -(tension_now @ jac[tendon])
        if muscle_ids.size:
            data.ctrl[muscle_ids] = [np.interp(t, trial.time_s, row) for row in excitations]
        mujoco.mj_step2(model, data)
    angles = {j: np.interp(trial.time_s, sim_t, sim_q[:, i]) for i, j in enumerate(joints)}
    return Replay(trial.time_s.copy(), angles)
