"""Synthetic measured trials: exotendon tensions as multisines (a sum of sines with random phases, from
``seed``) or staircases (levels held, joined by ramps at two speeds) that move the finger through its range, simulated by :func:`replay_measured` on a model, with
Gaussian sensor noise on the angles. Different seeds give different inputs (fitting vs held-out trials).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import nnls

from fingerexo_cli.model.effects import EffectInstance, make_plan
from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.workflows.diagnose.replay import cables_as_measured, replay_measured
from fingerexo_cli.model.index import named
from fingerexo_cli.workflows.diagnose.noise import colored
from fingerexo_cli.workflows.diagnose.poses import pose_path_tensions

FREQUENCIES_HZ = (0.15, 0.27, 0.41, 0.63, 0.9)   # multisine components (below the finger's ~4 Hz mode)
# Chosen on the prior design (anatomy.Design()) so its finger sweeps MCP 0-70, PIP 0-55, DIP 0-90 deg (DIP
# is the most compliant joint): BASE_TENSION_N with AMPLITUDE_N. On another model the bases move by the
# difference between its holding tensions and the prior design's (HOLD_REF_N: the tensions that hold the
# relaxed finger at HOLD_POSE_DEG, :func:`holding_tensions`), so a more loaded finger is moved about the
# same posture (floor MIN_BASE_N).
BASE_TENSION_N = {"TFD": 1.0, "TFP": 1.2, "TE": 1.4}
AMPLITUDE_N = {"TFD": 0.35, "TFP": 1.0, "TE": 0.5}
HOLD_POSE_DEG = {"mcp": 35.0, "pip": 30.0, "dip": 30.0}
HOLD_REF_N = {"TFD": 1.25, "TFP": 1.58, "TE": 1.89}   # holding_tensions of the prior design (tested)
MIN_BASE_N = 0.3


def holding_tensions(model: mujoco.MjModel, exotendons: list[str],
                     pose_deg: dict[str, float] = HOLD_POSE_DEG) -> np.ndarray:
    """Non-negative exotendon tensions (N) that best cancel the model's passive joint torques (joint and
    tendon springs, passive muscle force, gravity) at ``pose_deg``, the cables' own force off."""

    data = mujoco.MjData(model)
    joints = [j for j in pose_deg if j in {model.joint(i).name for i in range(model.njnt)}]
    for joint in joints:
        data.qpos[named(model).qpos(joint)] = np.deg2rad(pose_deg[joint])
    with cables_as_measured(model, exotendons):
        mujoco.mj_forward(model, data)
        passive = data.qfrc_passive - data.qfrc_bias + data.qfrc_actuator
    jac = np.zeros((model.ntendon, model.nv))
    mujoco.mju_sparse2dense(jac, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
    dofs = [named(model).dof(j) for j in joints]
    tendons = [named(model).tendon_of(e) for e in exotendons]
    if not tendons or not dofs:       # an empty least-squares problem: nothing to hold (and nnls's C code
        return np.zeros(len(tendons))  # is undefined on an empty matrix)
    tension, _ = nnls(jac[np.ix_(tendons, dofs)].T, passive[dofs])   # applied -J^T T balances the passive torque
    return tension


def multisine(time_s: np.ndarray, rng: np.random.Generator, base: float, amplitude: float) -> np.ndarray:
    phases = rng.uniform(0, 2 * np.pi, len(FREQUENCIES_HZ))
    signal = sum(np.sin(2 * np.pi * f * time_s + p) for f, p in zip(FREQUENCIES_HZ, phases))
    ramp = np.clip(time_s / 0.5, 0.0, 1.0)            # start from rest
    return np.maximum(base + amplitude * ramp * signal / np.sqrt(len(FREQUENCIES_HZ) / 2), 0.0)


LEVELS = (-1.0, -0.5, 0.0, 0.5, 1.0)     # staircase: tension levels, multiples of the amplitude
HOLD_S = 1.0                              # each level held this long (the finger comes to rest)
RAMP_S = (0.3, 1.5)                       # level changes, fast or slow (speed reversals at two speeds)
INPUTS = ("multisine", "staircase", "poses")


def staircase(time_s: np.ndarray, rng: np.random.Generator, base: float, amplitude: float) -> np.ndarray:
    """Tension levels held for HOLD_S, joined by ramps of RAMP_S[0] or RAMP_S[1] (drawn per change): the
    finger rests at several postures and loads (where dry friction sticks and viscous damping does not
    act) and moves between them at two speeds in both directions (a dry friction's force is the same at
    both, a viscous one's is not). Levels and ramp speeds are drawn from ``rng``; consecutive levels differ."""
    knots_t, knots_v, t, level = [0.0], [0.0], 0.0, 0.0
    while t < time_s[-1]:
        knots_t.append(t + HOLD_S)
        knots_v.append(level)
        level = rng.choice([v for v in LEVELS if v != level])
        t += HOLD_S + rng.choice(RAMP_S)
        knots_t.append(t)
        knots_v.append(level)
    signal = np.interp(time_s, knots_t, knots_v)
    return np.maximum(base + amplitude * signal, 0.0)


def synthesize(model: mujoco.MjModel, exotendons: list[str], duration_s: float = 10.0, rate_hz: float = 100.0,
               noise_deg: float = 0.0, seed: int = 0, outputs: list[str] | None = None,
               path: Path | None = None, effects: list[EffectInstance] | None = None,
               noise_cutoff_hz: float | None = None, drift_deg: float = 0.0,
               load_cell_noise_N: float | None = None, input_delay_s: float = 0.0,
               input_design: str = "multisine", settle_s: float = 0.0, noise_seed: int | None = None,
               noise_ar1_rho: float | None = None, design_model: mujoco.MjModel | None = None) -> MeasuredTrial:
    """A measured trial from ``model`` with hidden ``effects`` added (none: the nominal model).
    ``noise_seed`` (not None) draws the noise apart from the inputs: trials of one ``seed`` and different
    noise seeds repeat the same input, as a rig repeats a motion (the diagnosis reads the noise's size,
    of any colour, from their differences).
    ``noise_deg`` = 0 gives the noise-free truth for the same inputs (same ``seed``). The noise is white,
    low-pass filtered at ``noise_cutoff_hz`` (an encoder's filter) or an AR(1) process (``noise_ar1_rho``:
    slow noise), plus a slow drift of SD ``drift_deg`` (:func:`.noise.colored`). ``load_cell_noise_N`` (not None) adds the finger-side tension a
    load cell would read (``force_finger_<EXO>``: the tension that reached the finger in the simulation, after
    the hidden slack and friction, plus Gaussian noise of that SD). ``input_delay_s`` delays the tension that
    reaches the model behind the one recorded (a transport delay of the rig: an effect outside the
    library, for the workflow's ``partial`` verdict). ``input_design``: ``multisine`` (the default),
    ``staircase`` (levels, holds and speed reversals at two speeds: :func:`staircase`) or ``poses`` (the
    tensions that carry the nominal finger along a path of postures where it holds still under constant
    tensions, the trial starting at rest at the first: :mod:`.poses`; for a finger that tension inputs
    about one posture would drive into its stops, as the calibrated default; planned on ``design_model``
    where given, ``model`` otherwise: the hidden effects never enter the plan). ``settle_s`` > 0:
    the finger first settles for that long under the first sample's tensions, unrecorded, so the trial
    starts at rest (by default it starts from the straight finger, which drops into flexion within
    0.1 s: a transient that a friction remembers, so a replay from the noisy first sample is biased)."""
    if input_design not in INPUTS:
        raise ValueError(f"input_design {input_design!r}: one of {', '.join(INPUTS)}")
    rng = np.random.default_rng(seed)
    time = np.arange(0.0, duration_s + 1e-9, 1.0 / rate_hz)
    start: dict[str, float] = {}
    if input_design == "poses":
        tension, start = pose_path_tensions(model if design_model is None else design_model, exotendons, time, rng)
    else:
        shape = multisine if input_design == "multisine" else staircase
        held = dict(zip(exotendons, holding_tensions(model, exotendons)))
        base = {e: max(BASE_TENSION_N.get(e, 2.0) + held[e] - HOLD_REF_N.get(e, held[e]), MIN_BASE_N)
                for e in exotendons}
        tension = {e: shape(time, rng, base[e], AMPLITUDE_N.get(e, 1.0)) for e in exotendons}
    applied = {e: np.interp(time - input_delay_s, time, v) for e, v in tension.items()} if input_delay_s else tension
    simulated = _simulated(make_plan(model, exotendons, effects or []), time, applied, exotendons, outputs,
                           int(round(settle_s * rate_hz)), start)
    noise, drift = np.deg2rad(noise_deg), np.deg2rad(drift_deg)
    if noise_seed is not None:
        rng = np.random.default_rng([seed, noise_seed])
    if noise_cutoff_hz is None and noise_ar1_rho is None and drift == 0:
        angles = {j: q + (rng.normal(0.0, noise, q.shape) if noise > 0 else 0.0) for j, q in simulated.angle_rad.items()}
    else:
        angles = {j: q + colored(rng, len(q), noise, rate_hz, noise_cutoff_hz, drift, ar1_rho=noise_ar1_rho)
                  for j, q in simulated.angle_rad.items()}
    finger = {}
    if load_cell_noise_N is not None:       # what reached the finger in the simulation (slack and friction)
        finger = {e: np.maximum(simulated.delivered_N[e] + rng.normal(0.0, load_cell_noise_N, len(time)), 0.0)
                  for e in exotendons}
    return MeasuredTrial(path or Path("synthetic"), time, tension, {}, angles, finger)


def _simulated(plan, time: np.ndarray, applied: dict[str, np.ndarray], exotendons: list[str],
               outputs: list[str] | None, n_settle: int, start_rad: dict[str, float]):
    """The replay of ``applied`` from rest at ``start_rad`` (joints not named: straight); with ``n_settle`` > 0
    samples of the first tensions before it, dropped again (the recorded trial starts where the finger
    came to rest)."""
    def at_start(samples: int) -> dict[str, np.ndarray]:
        return {j: np.full(samples, q) for j, q in start_rad.items()}

    if n_settle <= 0:
        return replay_measured(plan, MeasuredTrial(Path("synthetic"), time, applied, {}, at_start(len(time))),
                               exotendons, outputs)
    dt = time[1] - time[0]
    long_time = np.r_[time[0] - dt * np.arange(n_settle, 0, -1), time]
    long = {e: np.r_[np.full(n_settle, v[0]), v] for e, v in applied.items()}
    sim = replay_measured(plan, MeasuredTrial(Path("synthetic"), long_time, long, {}, at_start(len(long_time))),
                          exotendons, outputs)

    def recorded(series):
        return None if series is None else {k: v[n_settle:] for k, v in series.items()}

    return replace(sim, time_s=time, angle_rad=recorded(sim.angle_rad), velocity_rad_s=recorded(sim.velocity_rad_s),
                   delivered_N=recorded(sim.delivered_N))
