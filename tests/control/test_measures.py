"""Controller measures against a system with a known answer: an underdamped second-order plant."""

import numpy as np
import pytest

from fingerexo_cli.control.measures import effort, step_measures


@pytest.mark.parametrize("zeta, wn", [(0.2, 10.0), (0.5, 4.0), (0.7, 20.0)])
def test_step_measures_match_second_order_closed_form(zeta, wn):
    t = np.linspace(0.0, 12.0 / (zeta * wn), 200001)
    wd = wn * np.sqrt(1 - zeta**2)
    phi = np.arccos(zeta)
    y = 1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / np.sqrt(1 - zeta**2)
    m = step_measures(t, 2.0 * y, reference=2.0)
    assert m["overshoot"] == pytest.approx(np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), rel=1e-3)
    # 10-90 % rise time: solve the closed form numerically on a fine grid as the reference
    t10 = t[np.argmax(y >= 0.1)]
    t90 = t[np.argmax(y >= 0.9)]
    assert m["rise_time_s"] == pytest.approx(t90 - t10, abs=2 * (t[1] - t[0]))
    # 2 % settling lies within one damped half-period below the time the decay envelope
    # exp(-zeta wn t)/sqrt(1 - zeta^2) reaches 0.02
    envelope = -np.log(0.02 * np.sqrt(1 - zeta**2)) / (zeta * wn)
    assert envelope - np.pi / wd - 1e-6 <= m["settling_time_s"] <= envelope + 1e-6
    assert abs(m["steady_state_error"]) < 1e-3


def test_first_order_response_has_no_overshoot_and_known_rise_time():
    tau = 0.3
    t = np.linspace(0, 5, 50001)
    m = step_measures(t, 1 - np.exp(-t / tau), reference=1.0)
    assert m["overshoot"] == 0.0
    assert m["rise_time_s"] == pytest.approx(tau * np.log(9.0), rel=1e-3)
    assert m["settling_time_s"] == pytest.approx(tau * np.log(50.0), rel=1e-3)


def test_effort_counts_only_positive_work():
    t = np.linspace(0, 1, 101)
    tension = np.full((101, 1), 10.0)
    velocity = np.where(t < 0.5, -0.01, 0.01)[:, None]     # shortening, then lengthening
    e = effort(t, tension * -velocity, tension, np.full((101, 2), 0.2))     # power = tension x shortening speed
    assert e["device_peak_power_W"] == pytest.approx(0.1)
    assert e["device_work_J"] == pytest.approx(0.1 * 0.5, rel=0.03)
    assert e["patient_mean_excitation"] == pytest.approx(0.2)
