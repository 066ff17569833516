"""The transmission between motor and finger, from a rig that measures both ends of a cable: the motor-side
tension ``force_<EXO>`` and a load cell's finger-side tension ``force_finger_<EXO>``.

With both, the loss along the cable is seen directly, not through the angles: each transmission effect
of the library is fitted to T_finger against T_motor and the cable's sliding speed v (+: lengthening,
the finger drawing the cable out; from the measured angles through the model's tendon paths):

* none: T_finger = T_motor;
* ``cable_slack``: T_finger = max(T_motor - s, 0);
* ``tendon_friction`` (linear): T_finger = T_motor (1 + mu sgn v);
* ``tendon_friction_capstan``: T_finger = T_motor e^(a sgn v) (Euler-Eytelwein, a = mu x wrap angle).

Samples where the cable slides slowly (|v| < MIN_SPEED_M_S: it sticks, the friction is anywhere within
its bounds; in MuJoCo's soft friction constraint it is still below them) are left out. Each form has one parameter (bounded as in the library), fitted by a bounded
scalar search; the forms are compared by BIC, and one is named only if it beats "none" by more than
10 ln N (the fitting trials' rule without held-out data, :mod:`.identify`). The angle-based diagnosis
then leaves the transmission effects out at that exotendon: the finger is driven by the measured
finger-side tension (:mod:`.replay`).
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.optimize import minimize_scalar
from scipy.signal import savgol_filter

from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.effects import LIBRARY
from fingerexo_cli.model.index import named

TRANSMISSION_EFFECTS = ("cable_slack", "tendon_friction", "tendon_friction_capstan")
# Slower than this the law does not hold: the cable sticks, its direction is lost in the angle noise, and
# MuJoCo's friction constraint is soft (its force reaches the bound only over a few mm/s of sliding).
MIN_SPEED_M_S = 5e-3
SPEED_WINDOW_S = 0.15


def tendon_speeds(model: mujoco.MjModel, exotendons: list[str], time_s: np.ndarray,
                  angle_rad: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each exotendon's sliding speed, m/s (+: lengthening), along the angles (the model's tendon path at
    every sample, the joints not given at their reference angle; Savitzky-Golay derivative)."""
    data = mujoco.MjData(model)
    tendons = [named(model).tendon_of(e) for e in exotendons]
    qadr = {j: named(model).qpos(j) for j in angle_rad}
    length = np.zeros((len(time_s), len(tendons)))
    for k in range(len(time_s)):
        for j, adr in qadr.items():
            data.qpos[adr] = angle_rad[j][k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        length[k] = data.ten_length[tendons]
    dt = float(np.median(np.diff(time_s)))
    window = max(5, int(round(SPEED_WINDOW_S / dt)) | 1)
    if window > len(time_s):
        return {e: np.gradient(length[:, i], time_s) for i, e in enumerate(exotendons)}
    return {e: savgol_filter(length[:, i], window, 3, deriv=1, delta=dt) for i, e in enumerate(exotendons)}


def delivered(form: str, value: float, tension_N: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    """T_finger of a transmission form (module docstring) with its one parameter ``value``."""
    direction = np.sign(speed_m_s)
    if form == "cable_slack":
        return np.maximum(tension_N - value, 0.0)
    if form == "tendon_friction":
        return tension_N * (1.0 + value * direction)
    if form == "tendon_friction_capstan":
        return tension_N * np.exp(value * direction)
    return tension_N


def fit_transmission(model: mujoco.MjModel, exotendons: list[str], trials: list[MeasuredTrial]) -> list[dict]:
    """For every exotendon whose finger-side tension all ``trials`` measure: each form's fit and BIC, the
    form named (or none), and the tension misfit before and after, N."""
    out = []
    measured = [e for e in exotendons if trials and all(e in t.finger_tension_N for t in trials)]
    if not measured:
        return out
    speeds = [tendon_speeds(model, measured, t.time_s, t.angle_rad) for t in trials]
    for e in measured:
        motor = np.concatenate([t.tension_N[e] for t in trials])
        finger = np.concatenate([t.finger_tension_N[e] for t in trials])
        speed = np.concatenate([s[e] for s in speeds])
        sliding = np.abs(speed) > MIN_SPEED_M_S
        motor, finger, speed = motor[sliding], finger[sliding], speed[sliding]
        n = len(motor)
        if n < 10:
            out.append({"exotendon": e, "named": None, "reason": "the cable hardly slides", "forms": []})
            continue

        def sse(form, value):
            r = finger - delivered(form, value, motor, speed)
            return float(r @ r)

        forms = [{"form": "none", "parameters": {}, "sse": sse("none", 0.0), "k": 0}]
        for form in TRANSMISSION_EFFECTS:
            param = LIBRARY[form].params[0]
            best = minimize_scalar(lambda v: sse(form, v), bounds=(param.lo, param.hi), method="bounded",
                                   options={"xatol": 1e-6 * (param.hi - param.lo)})
            forms.append({"form": form, "parameters": {param.name: float(best.x)}, "sse": float(best.fun), "k": 1})
        for f in forms:
            f["bic"] = float(n * np.log(max(f["sse"], 1e-300) / n) + f["k"] * np.log(n))
            f["rms_N"] = float(np.sqrt(f["sse"] / n))
        forms.sort(key=lambda f: f["bic"])
        none = next(f for f in forms if f["form"] == "none")
        best = forms[0]
        named_form = best if best["form"] != "none" and none["bic"] - best["bic"] > 10.0 * np.log(n) else None
        out.append({"exotendon": e, "samples_sliding": n,
                    "named": {"name": named_form["form"], "location": e, "parameters": named_form["parameters"]}
                    if named_form else None,
                    "rms_N_before": none["rms_N"], "rms_N_after": (named_form or none)["rms_N"],
                    "forms": [{k: f[k] for k in ("form", "parameters", "rms_N", "bic")} for f in forms]})
    return out
