"""Pose-path inputs (workflows/diagnose/poses.py) on the calibrated default finger: the stability map
says where constant cable tensions hold the finger (checked against a simulation), and the planned
tensions carry the nominal finger along its path, inside its stops."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.index import named
from fingerexo_cli.workflows.diagnose import poses
from fingerexo_cli.workflows.diagnose.replay import cables_as_measured, replay_measured, tensions_as_inputs
from fingerexo_cli.workflows.diagnose.run import exotendons_of
from fingerexo_cli.workflows.diagnose.synth import synthesize

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def finger():
    model = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "finger_exo.xml"))
    return model, exotendons_of(model)


@pytest.fixture(scope="module")
def lattice(finger):
    return poses.stable_lattice(*finger)


def _held(model, exotendons, pose_rad: dict[str, float], seconds: float = 1.0) -> float:
    """The largest joint excursion (rad) of the finger started at rest at ``pose_rad`` and held there by
    constant holding tensions, nudged by 0.5 deg at every joint."""
    tension, _ = poses.holding(model, exotendons, pose_rad)
    time_s = np.arange(0.0, seconds + 1e-9, 0.01)
    start = {j: q + np.deg2rad(0.5) for j, q in pose_rad.items()}
    trial = MeasuredTrial(Path("held"), time_s, {e: np.full(len(time_s), t) for e, t in zip(exotendons, tension)},
                          {}, {j: np.full(len(time_s), q) for j, q in start.items()}, {})
    replayed = replay_measured(model, trial, exotendons, list(pose_rad))
    return max(float(np.max(np.abs(replayed.angle_rad[j] - q))) for j, q in pose_rad.items())


def test_the_stability_map_agrees_with_a_simulation_of_the_held_finger(finger, lattice):
    """Where the map says a posture's slowest mode grows, the finger held there by constant tensions runs
    away from it (more than 10 deg in 1 s); where it says every mode decays fast, it stays (within 1 deg).
    The calibrated finger's usable postures are the minority: constant tensions cannot hold it mid-range."""
    model, exotendons = finger
    rng = np.random.default_rng(0)
    reachable = np.isfinite(lattice.decay_per_s)
    growing = np.argwhere(reachable & (lattice.decay_per_s < -5.0))
    decaying = np.argwhere(lattice.decay_per_s > 5.0)
    assert len(growing) > 0 and len(decaying) > 0
    assert lattice.usable.mean() < 0.5
    for idx in growing[rng.choice(len(growing), 3, replace=False)]:
        pose = dict(zip(lattice.joints, lattice.pose(tuple(idx))))
        assert _held(model, exotendons, pose) > np.deg2rad(10.0), pose
    for idx in decaying[rng.choice(len(decaying), 3, replace=False)]:
        pose = dict(zip(lattice.joints, lattice.pose(tuple(idx))))
        assert _held(model, exotendons, pose) < np.deg2rad(1.0), pose


def test_holding_tensions_give_the_asked_acceleration(finger):
    """The inverse-dynamics tensions, applied along the cables at (q, qd), make MuJoCo's forward dynamics
    accelerate the finger at the asked qdd (the cables' tensions alone: no muscle active)."""
    model, exotendons = finger
    pose = {"mcp": np.deg2rad(55.0), "pip": np.deg2rad(105.0), "dip": np.deg2rad(40.0)}
    velocity = {"mcp": 0.8, "pip": -0.2, "dip": 1.1}
    acceleration = {"mcp": 3.0, "pip": -1.0, "dip": 2.0}
    tension, residual = poses.holding(model, exotendons, pose, None, velocity, acceleration)
    assert residual < 1e-9 and np.all(tension > 0)
    index = named(model)
    data = mujoco.MjData(model)
    actuators = [index.actuator(e) for e in exotendons]
    for j in pose:
        data.qpos[index.qpos(j)] = pose[j]
        data.qvel[index.dof(j)] = velocity[j]
    data.ctrl[actuators] = tension
    with cables_as_measured(model, exotendons), tensions_as_inputs(model, actuators):
        mujoco.mj_forward(model, data)
    np.testing.assert_allclose([data.qacc[index.dof(j)] for j in pose], list(acceleration.values()), atol=1e-6)


def test_planned_tensions_carry_the_finger_along_its_path_inside_its_stops(finger):
    """The nominal finger under the planned tensions stays within TRACK_TOLERANCE_DEG of its path, never
    within LIMIT_MARGIN_DEG - that of a stop, and the path moves MCP and DIP through at least 40 deg;
    the same seed plans the same tensions."""
    model, exotendons = finger
    time_s = np.arange(0.0, 10.0 + 1e-9, 0.01)
    tensions, start = poses.pose_path_tensions(model, exotendons, time_s, np.random.default_rng(12))
    again, _ = poses.pose_path_tensions(model, exotendons, time_s, np.random.default_rng(12))
    for e in exotendons:
        np.testing.assert_array_equal(tensions[e], again[e])
        assert np.all(tensions[e] >= 0)
    trial = MeasuredTrial(Path("planned"), time_s, tensions, {}, {j: np.full(len(time_s), q) for j, q in start.items()}, {})
    replayed = replay_measured(model, trial, exotendons, list(start))
    inside = np.deg2rad(poses.LIMIT_MARGIN_DEG - poses.TRACK_TOLERANCE_DEG)
    for joint, q in replayed.angle_rad.items():
        lo, hi = model.jnt_range[model.joint(joint).id]
        assert q.min() >= max(lo, 0.0) + inside - 1e-9 and q.max() <= hi - inside + 1e-9, joint
    for joint in ("mcp", "dip"):
        assert np.ptp(replayed.angle_rad[joint]) >= np.deg2rad(40.0), joint


def test_a_poses_trial_starts_at_rest_where_its_path_begins(finger):
    """synthesize(input_design='poses', settle_s=1): the recorded trial's first sample is the path's first
    posture (no transient from the straight finger), and its first second is nearly still."""
    model, exotendons = finger
    time_s = np.arange(0.0, 4.0 + 1e-9, 0.01)
    _, start = poses.pose_path_tensions(model, exotendons, time_s, np.random.default_rng(3))
    trial = synthesize(model, exotendons, duration_s=4.0, seed=3, input_design="poses", settle_s=1.0)
    for joint, q in start.items():
        assert abs(trial.angle_rad[joint][0] - q) < np.deg2rad(0.5), joint
        assert np.ptp(trial.angle_rad[joint][:10]) < np.deg2rad(0.5), joint


def test_synth_plans_poses_on_the_default_finger_and_says_so_where_it_cannot(tmp_path):
    """`fingerexo synth` (``--input auto``) plans a pose path on the default finger and starts it settled;
    on the virtual rig, whose links rock on strap hinges the plan does not hold, it says why and uses the
    multisines; asked for poses there, it refuses in one line with exit code 2."""
    from typer.testing import CliRunner

    from fingerexo_cli.cli import app
    from fingerexo_cli.workflows.diagnose.matrix import rig_text

    runner = CliRunner()
    done = runner.invoke(app, ["synth", "--out", str(tmp_path / "t.csv"), "--duration-s", "2"])
    assert done.exit_code == 0 and "inputs poses, settled 1 s" in " ".join(done.output.split()), done.output
    rig = tmp_path / "rig.xml"
    rig.write_text(rig_text())
    fallback = runner.invoke(app, ["synth", "--model", str(rig), "--out", str(tmp_path / "r.csv"), "--duration-s", "2"])
    text = " ".join(fallback.output.split())
    assert fallback.exit_code == 0 and "inputs multisine (no planned path" in text and "settled 0 s" in text, text
    refused = runner.invoke(app, ["synth", "--model", str(rig), "--input", "poses", "--out", str(tmp_path / "p.csv"),
                                  "--duration-s", "2"])
    assert refused.exit_code == 2 and len(refused.output.strip().splitlines()) == 1, refused.output
    assert str(rig) in refused.output and "--input poses" in refused.output
