"""The controllers' map from joint torque to cable tensions (``DeviceController.tensions``) on the default
model's own pulley moment arms."""

from __future__ import annotations

import mujoco
import numpy as np

from fingerexo_cli.control import CONTROLLERS, SensorReadings
from fingerexo_cli.names import FINGER_JOINTS
from tests.conftest import MODELS

EXO = ("TFD", "TFP", "TE")


def _arms() -> np.ndarray:
    """R (finger joints x exotendons, flexion positive) at the straight finger, as the device hook reads it."""
    model = mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    ids = [model.actuator(e).id for e in EXO]
    dofs = [model.jnt_dofadr[model.joint(j).id] for j in FINGER_JOINTS]
    return -moment[np.ix_(ids, dofs)].T


def _at_reference(floor_N=None) -> SensorReadings:
    zero = np.zeros(3)
    return SensorReadings(0.0, zero, zero, zero, zero, zero, floor_N)


def test_no_cable_goes_below_its_pretension_and_the_others_balance_its_torque():
    """At zero tracking error an impedance device asks for no torque: every cable at least at its floor
    (0.5 N, or its pretension where that is higher) and the others raised until the device's net torque is
    a fraction of what the floors alone would apply. With TFD preloaded (18 N, as on the calibrated model)
    TFD stays at its preload and TFP and TE pull against it."""
    arms = _arms()
    device = CONTROLLERS["impedance"]()
    device.moment_arm_m = arms
    for floor in (np.zeros(3), np.array([18.0, 0.0, 0.0])):
        floor_N = np.maximum(floor, device.min_tension_N)
        tension = device.tensions(_at_reference(floor), 0.001)
        assert np.all(tension >= floor_N - 1e-12)
        assert np.linalg.norm(arms @ tension) < 0.5 * np.linalg.norm(arms @ floor_N)
    assert tension[0] == 18.0                                   # the preloaded cable is not asked for more
    assert tension[1] > 5.0 and tension[2] > 5.0                # the others pull against it
