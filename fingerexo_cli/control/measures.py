"""Controller measures (paper §2, III): on a step or ramp response, steady-state error, rise time,
maximum overshoot and settling time; on any trial, device effort (exotendon work, peak power) and the
patient's effort (mean muscle excitation).

Definitions (for a step from y0 to a final reference r):
* rise time: first time the response reaches 90 % of the step minus the first time it reaches 10 %;
* overshoot: (max(y) - r) / (r - y0), as a fraction (0 if never above r);
* settling time: last time the response is outside a +-2 % band around r;
* steady-state error: r - mean(y over the last 10 % of the record).
"""

from __future__ import annotations

import numpy as np


def step_measures(time_s: np.ndarray, response: np.ndarray, reference: float, initial: float | None = None,
                  band: float = 0.02) -> dict[str, float]:
    t = np.asarray(time_s, dtype=float)
    y = np.asarray(response, dtype=float)
    y0 = float(y[0] if initial is None else initial)
    span = reference - y0
    frac = (y - y0) / span
    def first(level):
        idx = np.nonzero(frac >= level)[0]
        if not idx.size:
            return float("nan")
        i = idx[0]
        if i == 0:
            return float(t[0])
        return float(t[i - 1] + (level - frac[i - 1]) / (frac[i] - frac[i - 1]) * (t[i] - t[i - 1]))
    rise = first(0.9) - first(0.1)
    overshoot = max(0.0, float(np.max(frac) - 1.0))
    outside = np.nonzero(np.abs(frac - 1.0) > band)[0]
    settling = float(t[outside[-1] + 1] - t[0]) if outside.size and outside[-1] + 1 < len(t) else (
        float("nan") if outside.size else 0.0)
    tail = y[int(0.9 * len(y)):]
    return {"rise_time_s": rise, "overshoot": overshoot, "settling_time_s": settling,
            "steady_state_error": float(reference - tail.mean())}


def effort(time_s: np.ndarray, power_W: np.ndarray, tension_N: np.ndarray,
           muscle_excitation: np.ndarray) -> dict[str, float]:
    """Device: positive work and peak of the power its actuators deliver (``power_W``, one column per
    actuator), mean total cable tension (``tension_N``, >= 0; the cables only); patient: mean muscle
    excitation."""
    dt = float(np.mean(np.diff(time_s))) if len(time_s) > 1 else 0.0
    return {"device_work_J": float(np.sum(np.maximum(power_W, 0.0)) * dt),
            "device_peak_power_W": float(power_W.max()) if power_W.size else 0.0,
            "device_mean_tension_N": float(np.mean(tension_N.sum(axis=1))) if tension_N.size else 0.0,
            "patient_mean_excitation": float(np.mean(muscle_excitation)) if muscle_excitation.size else float("nan")}
