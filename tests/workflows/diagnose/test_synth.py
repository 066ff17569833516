"""The synthetic trials' inputs: the staircase design holds levels (the finger comes to rest) and moves
between them at two speeds in both directions; an unknown design is refused."""

from __future__ import annotations

import numpy as np
import pytest

from fingerexo_cli.workflows.diagnose.synth import HOLD_S, RAMP_S, staircase, synthesize
from fingerexo_cli.workflows.diagnose.matrix import rig_model

EXO = ["TFD", "TFP", "TE"]


def test_the_staircase_holds_levels_and_changes_them_at_two_speeds_both_ways():
    time = np.arange(0.0, 30.0 + 1e-9, 0.01)
    tension = staircase(time, np.random.default_rng(4), base=1.0, amplitude=0.5)
    slope = np.diff(tension) / 0.01
    flat = np.abs(slope) < 1e-9
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, flat.astype(int), 0]) != 0).reshape(-1, 2), axis=1).ravel()
    assert runs.min() * 0.01 >= HOLD_S - 0.02                     # every hold lasts HOLD_S
    moving = slope[~flat]
    assert (moving > 0).any() and (moving < 0).any()              # rises and falls
    speeds = {round(float(v), 2) for v in np.abs(moving)}
    assert len(speeds) >= 2 and max(speeds) / min(speeds) >= RAMP_S[1] / RAMP_S[0] * 0.9, speeds


def test_the_finger_rests_during_the_holds():
    model = rig_model()
    trial = synthesize(model, EXO, duration_s=8.0, seed=3, input_design="staircase")
    tension = np.vstack([trial.tension_N[e] for e in EXO])
    still = np.all(np.abs(np.diff(tension, axis=1)) < 1e-12, axis=0)
    angles = np.vstack([trial.angle_rad[j] for j in ("mcp", "pip", "dip")])
    speed = np.abs(np.diff(angles, axis=1)) / np.diff(trial.time_s)
    # the last 0.5 s of each later hold: the finger has settled (< 0.5 deg/s), while the ramps move it (> 5 deg/s)
    settled = np.array([k >= 50 and still[k - 50:k + 1].all() for k in range(len(still))])
    settled[: int(HOLD_S * 100)] = False          # (the first hold: the finger settles from its start pose)
    assert np.rad2deg(speed[:, settled]).max() < 0.5
    assert np.rad2deg(speed[:, ~still]).max() > 5.0
    with pytest.raises(ValueError, match="input_design"):
        synthesize(model, EXO, duration_s=1.0, input_design="chirp")
