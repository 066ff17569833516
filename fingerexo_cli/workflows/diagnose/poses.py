"""Pose-path inputs: cable tensions that carry the finger through its range along postures where it holds
still under constant tensions.

A rig that pulls the exotendons with commanded tensions (open loop) can only sweep the postures at which
the finger, held by constant tensions, is stable: where the cables' co-contraction is large, their moment
arms' growth with flexion (dr/dq T) is a negative stiffness, and the finger runs into a stop within tens of
milliseconds. A replay of such a trial on any model but the exact truth diverges the same way. So the path
is planned on the model first (:func:`stable_lattice`):

* a lattice of postures (every LATTICE_STEP_DEG, at least LIMIT_MARGIN_DEG inside each joint's stops);
  at each, the non-negative tensions that hold the relaxed finger there (:func:`holding`: the cables' own
  force off, the passive joint and tendon springs, passive muscle force and gravity balanced by -J_t^T T);
  the posture is usable when they hold it exactly (residual below HOLD_TOLERANCE of the passive torque)
  and every mode of the linearised dynamics about it at those constant tensions decays at least at
  MIN_DECAY_PER_S (MuJoCo's ``mjd_transitionFD`` at that state: rate = ln|lambda| / timestep);
* a path of waypoints on the usable lattice (:func:`pose_path`), each segment straight and usable at every
  lattice point it passes (checked every LATTICE_STEP_DEG / 2), drawn from ``rng`` with the longer
  candidate segments preferred, so the trial sweeps as much of each joint's range as the finger allows;
  the finger moves between waypoints in a smooth (raised-cosine) transition of MOVE_S[0]..MOVE_S[1] s and
  rests at each for HOLD_S[0]..HOLD_S[1] s (speed reversals at several speeds, and rests where a dry
  friction sticks);
* the tensions are those that move the relaxed finger along the path, sample by sample, by inverse
  dynamics (:func:`holding` with the path's velocity and acceleration); the path is drawn again while the
  nominal finger's replay of them leaves it by more than TRACK_TOLERANCE_DEG; the trial starts at rest at
  the first waypoint. Tension rate then follows joint velocity closely (the moves are slower than the
  finger's ~4 Hz mode), so a delay of the tension reads much like a damping on these inputs.

The plan reads only the nominal model, not the hidden effects (the experimenter does not know them).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import nnls

from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.index import named
from fingerexo_cli.workflows.diagnose.replay import cables_as_measured, replay_measured, tensions_as_inputs

LATTICE_STEP_DEG = 5.0
LIMIT_MARGIN_DEG = 10.0
MIN_DECAY_PER_S = 0.5
HOLD_TOLERANCE = 1e-3
MOVE_S = (0.4, 1.5)
HOLD_S = (0.2, 0.8)
CANDIDATES = 40            # waypoints drawn per step; the longest usable segment among them is taken
TRACK_TOLERANCE_DEG = 3.0  # the nominal finger under the planned tensions stays this close to the path ...
REDRAWS = 20               # ... or the path is drawn again, up to this many times
FLEXION_JOINTS = ("mcp", "pip", "dip")


class NoStablePath(ValueError):
    """The model has no posture, or no path, that constant cable tensions can carry the finger along."""


@dataclass(frozen=True)
class StableLattice:
    """The usable postures of a model: ``usable[i, j, k]`` at ``axes_rad[0][i], axes_rad[1][j], ...``."""

    joints: tuple[str, ...]
    axes_rad: tuple[np.ndarray, ...]
    usable: np.ndarray
    decay_per_s: np.ndarray        # the slowest mode's decay rate (1/s; negative: it grows)

    def index(self, pose_rad: np.ndarray) -> tuple[int, ...] | None:
        idx = tuple(int(np.rint((p - a[0]) / (a[1] - a[0]))) if len(a) > 1 else 0 for p, a in zip(pose_rad, self.axes_rad))
        return idx if all(0 <= i < len(a) for i, a in zip(idx, self.axes_rad)) else None

    def pose(self, idx: tuple[int, ...]) -> np.ndarray:
        return np.array([a[i] for a, i in zip(self.axes_rad, idx)])

    def segment_usable(self, a_rad: np.ndarray, b_rad: np.ndarray) -> bool:
        step = np.deg2rad(LATTICE_STEP_DEG) / 2
        n = max(int(np.ceil(np.max(np.abs(b_rad - a_rad)) / step)), 1)
        for s in np.linspace(0.0, 1.0, n + 1):
            idx = self.index(a_rad + s * (b_rad - a_rad))
            if idx is None or not self.usable[idx]:
                return False
        return True


def holding(model: mujoco.MjModel, exotendons: list[str], pose_rad: dict[str, float],
            data: mujoco.MjData | None = None, velocity_rad_s: dict[str, float] | None = None,
            acceleration_rad_s2: dict[str, float] | None = None) -> tuple[np.ndarray, float]:
    """(T, relative residual): the non-negative exotendon tensions (N) that move the relaxed finger through
    ``pose_rad`` at ``velocity_rad_s`` and ``acceleration_rad_s2`` (none: hold it at rest; the other joints
    at qpos0, at rest), from MuJoCo's inverse dynamics with the cables' own force off: J_t^T T =
    qfrc_actuator - qfrc_inverse (the passive muscles' force minus the generalised force the motion needs),
    and the residual ||J_t^T T - that|| / ||that||."""
    data = mujoco.MjData(model) if data is None else data
    index = named(model)
    joints = [j for j in pose_rad if j in set(index.joint_names)]
    data.qpos[:] = model.qpos0
    data.qvel[:] = 0.0
    data.act[:] = 0.0
    data.ctrl[:] = 0.0
    for joint in joints:
        data.qpos[index.qpos(joint)] = pose_rad[joint]
        data.qvel[index.dof(joint)] = (velocity_rad_s or {}).get(joint, 0.0)
    with cables_as_measured(model, exotendons):
        mujoco.mj_forward(model, data)             # qfrc_actuator (mj_inverse does not compute it)
        data.qacc[:] = 0.0
        for joint in joints:
            data.qacc[index.dof(joint)] = (acceleration_rad_s2 or {}).get(joint, 0.0)
        mujoco.mj_inverse(model, data)
        needed = data.qfrc_actuator - data.qfrc_inverse
    dofs = [index.dof(j) for j in joints]
    tendons = [index.tendon_of(e) for e in exotendons]
    if not tendons or not dofs:
        return np.zeros(len(tendons)), 0.0
    jac = np.zeros((model.ntendon, model.nv))
    mujoco.mju_sparse2dense(jac, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
    tension, residual = nnls(jac[np.ix_(tendons, dofs)].T, needed[dofs])
    return tension, float(residual / max(np.linalg.norm(needed[dofs]), 1e-12))


def slowest_decay_per_s(model: mujoco.MjModel, exotendons: list[str], pose_rad: dict[str, float],
                        tension_N: np.ndarray, data: mujoco.MjData) -> float:
    """-max Re(s) over the modes of the dynamics linearised at rest at ``pose_rad`` under constant
    ``tension_N`` (s = ln(lambda) / dt of the one-step transition matrix)."""
    index = named(model)
    actuators = [index.actuator(e) for e in exotendons]
    data.qpos[:] = model.qpos0
    data.qvel[:] = 0.0
    data.act[:] = 0.0
    data.ctrl[:] = 0.0
    for joint, q in pose_rad.items():
        data.qpos[index.qpos(joint)] = q
    data.ctrl[actuators] = tension_N
    n = 2 * model.nv + model.na
    transition = np.zeros((n, n))
    with cables_as_measured(model, exotendons), tensions_as_inputs(model, actuators):
        mujoco.mj_forward(model, data)
        mujoco.mjd_transitionFD(model, data, 1e-6, 1, transition, None, None, None)
    magnitude = np.abs(np.linalg.eigvals(transition))
    magnitude = magnitude[magnitude > 0]
    return float(-np.log(magnitude.max()) / model.opt.timestep)


_LATTICES: dict[tuple, tuple[mujoco.MjModel, StableLattice]] = {}


def stable_lattice(model: mujoco.MjModel, exotendons: list[str]) -> StableLattice:
    """The usable postures of ``model``'s flexion joints (module docstring); cached per model object."""
    key = (id(model), tuple(exotendons))
    if key in _LATTICES and _LATTICES[key][0] is model:
        return _LATTICES[key][1]
    index = named(model)
    joints = tuple(j for j in FLEXION_JOINTS if j in set(index.joint_names))
    margin, step = np.deg2rad(LIMIT_MARGIN_DEG), np.deg2rad(LATTICE_STEP_DEG)
    axes = []
    for joint in joints:
        jid = model.joint(joint).id
        lo, hi = model.jnt_range[jid] if model.jnt_limited[jid] else (np.deg2rad(-90.0), np.deg2rad(120.0))
        lo, hi = max(lo, 0.0) + margin, hi - margin      # flexion from the straight finger; off the stops
        axes.append(lo + step * np.arange(int(np.floor((hi - lo) / step + 1e-9)) + 1))
    shape = tuple(len(a) for a in axes)
    decay = np.full(shape, -np.inf)
    data = mujoco.MjData(model)
    for idx in np.ndindex(*shape):
        pose = {j: float(a[i]) for j, a, i in zip(joints, axes, idx)}
        tension, residual = holding(model, exotendons, pose, data)
        if residual <= HOLD_TOLERANCE:
            decay[idx] = slowest_decay_per_s(model, exotendons, pose, tension, data)
    lattice = StableLattice(joints, tuple(axes), decay >= MIN_DECAY_PER_S, decay)
    _LATTICES[key] = (model, lattice)
    return lattice


def pose_path(lattice: StableLattice, time_s: np.ndarray,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, qd, qdd), each (samples, joints) in rad, rad/s, rad/s^2: waypoints on the usable lattice joined
    by usable straight segments, moves and rests of random length (module docstring)."""
    usable = np.argwhere(lattice.usable)
    if len(usable) == 0:
        raise NoStablePath("no posture where the finger holds still under constant cable tensions: "
                         "a tension-driven trial cannot sweep this model (use input_design 'multisine')")
    here = lattice.pose(tuple(usable[rng.integers(len(usable))]))
    knots_t, knots_q, t = [0.0], [here], 0.0
    while t < time_s[-1]:
        t += rng.uniform(*HOLD_S)
        knots_t.append(t)
        knots_q.append(here)
        picks = usable[rng.integers(len(usable), size=CANDIDATES)]
        options = [lattice.pose(tuple(p)) for p in picks]
        options = [q for q in options if np.any(q != here) and lattice.segment_usable(here, q)]
        if options:
            here = max(options, key=lambda q: float(np.max(np.abs(q - here))))
        t += rng.uniform(*MOVE_S)
        knots_t.append(t)
        knots_q.append(here)
    knots_t, knots_q = np.array(knots_t), np.array(knots_q)
    segment = np.clip(np.searchsorted(knots_t, time_s, side="right") - 1, 0, len(knots_t) - 2)
    span = knots_t[segment + 1] - knots_t[segment]
    s = np.clip((time_s - knots_t[segment]) / span, 0.0, 1.0)
    step = knots_q[segment + 1] - knots_q[segment]
    # a raised cosine: at rest at every knot
    q = knots_q[segment] + (0.5 - 0.5 * np.cos(np.pi * s))[:, None] * step
    qd = (0.5 * np.pi * np.sin(np.pi * s) / span)[:, None] * step
    qdd = (0.5 * np.pi**2 * np.cos(np.pi * s) / span**2)[:, None] * step
    return q, qd, qdd


def pose_path_tensions(model: mujoco.MjModel, exotendons: list[str], time_s: np.ndarray,
                       rng: np.random.Generator) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """(tensions per exotendon, N; the first posture, rad): the tensions that move the nominal finger along
    :func:`pose_path` (inverse dynamics, :func:`holding`), drawn again (up to REDRAWS times, from ``rng``)
    while the nominal model's replay of them leaves the path by more than TRACK_TOLERANCE_DEG."""
    lattice = stable_lattice(model, exotendons)
    data = mujoco.MjData(model)
    worst = np.inf
    for _ in range(REDRAWS):
        q, qd, qdd = pose_path(lattice, time_s, rng)
        tension = np.array([holding(model, exotendons, dict(zip(lattice.joints, q[i])), data,
                                    dict(zip(lattice.joints, qd[i])), dict(zip(lattice.joints, qdd[i])))[0]
                            for i in range(len(time_s))])
        tensions = {e: tension[:, k] for k, e in enumerate(exotendons)}
        start = {j: float(v) for j, v in zip(lattice.joints, q[0])}
        trial = MeasuredTrial(Path("planned"), time_s, tensions, {},
                              {j: np.full(len(time_s), v) for j, v in start.items()}, {})
        replayed = replay_measured(model, trial, exotendons, list(lattice.joints))
        off = max(float(np.max(np.abs(replayed.angle_rad[j] - q[:, k]))) for k, j in enumerate(lattice.joints))
        if off <= np.deg2rad(TRACK_TOLERANCE_DEG):
            return tensions, start
        worst = min(worst, off)
    raise NoStablePath(f"no planned path the finger follows under its tensions within {TRACK_TOLERANCE_DEG:g} deg "
                     f"in {REDRAWS} draws (best: {np.rad2deg(worst):.1f} deg off)")
