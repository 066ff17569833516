"""The controllers' map from joint torque to cable tensions (``DeviceController.tensions``) on the default
model's own pulley moment arms (``moment_arm_m``, tests/conftest.py)."""

from __future__ import annotations

import numpy as np

from fingerexo_cli.control import CONTROLLERS, SensorReadings


def _at_reference(floor_N=None) -> SensorReadings:
    zero = np.zeros(3)
    return SensorReadings(0.0, zero, zero, zero, zero, zero, floor_N)


def test_no_cable_goes_below_its_pretension_and_the_others_balance_its_torque(moment_arm_m):
    """At zero tracking error an impedance device asks for no torque: every cable at least at its floor
    (0.5 N, or its pretension where that is higher) and the others raised until the device's net torque is
    a fraction of what the floors alone would apply. With TFD preloaded (18 N, as on the calibrated model)
    TFD stays at its preload and TFP and TE pull against it."""
    arms = moment_arm_m
    device = CONTROLLERS["impedance"]()
    device.moment_arm_m = arms
    for floor in (np.zeros(3), np.array([18.0, 0.0, 0.0])):
        floor_N = np.maximum(floor, device.min_tension_N)
        tension = device.tensions(_at_reference(floor), 0.001)
        assert np.all(tension >= floor_N - 1e-12)
        assert np.linalg.norm(arms @ tension) < 0.5 * np.linalg.norm(arms @ floor_N)
    assert tension[0] == 18.0                                   # the preloaded cable is not asked for more
    assert tension[1] > 5.0 and tension[2] > 5.0                # the others pull against it
