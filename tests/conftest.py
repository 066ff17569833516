"""Shared fixtures: the repo's models and configs, the healthy trial (run once per session) and the default
model's exotendon moment arms."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
MODELS = REPO / "models"
CONFIGS = REPO / "configs"


def pytest_configure(config):
    """Compile the CMC's numba kernels once, in this (controlling) process, before any test or worker runs:
    their cache in ``__pycache__`` is then loaded by every xdist worker and every CLI subprocess, instead of
    each process that runs a trial first on a fresh checkout compiling them all itself (~12 s each)."""
    if hasattr(config, "workerinput"):          # an xdist worker: the controller has done it
        return
    try:
        from fingerexo_cli.batch.plan import load_trial
        from fingerexo_cli.sim.trial import run_trial

        run_trial(load_trial(CONFIGS / "healthy.yaml", ["trajectory.duration_s=0.05"]))
    except Exception:                             # the tests report what is wrong; this only saves time
        pass


def shared_path(*parts: str) -> Path:
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"../shared/{'/'.join(parts)} is not present beside the checkout (CI provides it)")
    return path


@pytest.fixture(scope="session")
def healthy_result():
    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.sim.trial import run_trial

    return run_trial(load_trial(CONFIGS / "healthy.yaml"))


@pytest.fixture(scope="session")
def moment_arm_m():
    """The default model's exotendon moment arms R (finger joints x TFD, TFP, TE; flexion positive) at
    the initial pose, as the device hook (``ControllerInLoop``) reads them."""
    import mujoco
    import numpy as np

    from fingerexo_cli.model.build import load_model
    from fingerexo_cli.names import FINGER_JOINTS

    model = load_model(MODELS / "finger_exo.xml")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    ids = [model.actuator(e).id for e in ("TFD", "TFP", "TE")]
    dofs = [model.jnt_dofadr[model.joint(j).id] for j in FINGER_JOINTS]
    arms = -moment[np.ix_(ids, dofs)].T
    assert np.any(arms != 0), "expected the exotendons to have non-zero moment arms about the finger joints"
    return arms
