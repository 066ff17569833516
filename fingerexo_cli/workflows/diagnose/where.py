"""The locate stage of a diagnosis, where simulation and measurement disagree: the residual per output
channel and where it concentrates (angle range, flexion vs extension, part of the trial), and whether it
is noise (whiteness of the residual, its cross-correlation with the inputs, as in system identification:
Ljung 1999, §16.6)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.signal import savgol_filter

from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.effects import EffectInstance, make_plan
from fingerexo_cli.workflows.diagnose.replay import replay_measured

MAX_LAG = 25                 # samples (0.25 s at 100 Hz)
BAND = 1.96                  # 95 % band of a white residual's autocorrelation: +-1.96/sqrt(N)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def _xcorr(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    a = (a - a.mean()) / (a.std() or 1.0)
    b = (b - b.mean()) / (b.std() or 1.0)
    n = len(a)
    return np.array([np.mean(a[max(0, -k):n - max(0, k)] * b[max(0, k):n - max(0, -k)])
                     for k in range(-max_lag, max_lag + 1)])


def where(trials: list[MeasuredTrial], simulated: list[dict[str, np.ndarray]], outputs: list[str]) -> dict:
    """Residual analysis of measured - simulated for every output channel over ``trials``."""
    report = {}
    for j in outputs:
        r, q, v, part = [], [], [], []
        white_out, xmax = [], {}
        for trial, sim in zip(trials, simulated):
            res = trial.angle_rad[j] - sim[j]
            dt = float(np.median(np.diff(trial.time_s)))
            r.append(res)
            q.append(trial.angle_rad[j])
            v.append(savgol_filter(trial.angle_rad[j], max(5, int(round(0.15 / dt)) | 1), 3, deriv=1, delta=dt))
            part.append(np.minimum((3 * (trial.time_s - trial.time_s[0]) / np.ptp(trial.time_s)).astype(int), 2))
            acf = _xcorr(res, res, MAX_LAG)[MAX_LAG + 1:]
            white_out.append(float(np.mean(np.abs(acf) > BAND / np.sqrt(len(res)))))
            for name, tension in trial.tension_N.items():
                xmax[name] = max(xmax.get(name, 0.0), float(np.max(np.abs(_xcorr(res, tension, MAX_LAG)))))
        r, q, v, part = map(np.concatenate, (r, q, v, part))
        edges = np.percentile(q, [0, 100 / 3, 200 / 3, 100])
        bins = np.clip(np.searchsorted(edges, q, side="right") - 1, 0, 2)
        report[j] = {
            "rms_rad": _rms(r),
            "mean_rad": float(np.mean(r)),
            "by_angle_range": [{"from_rad": float(edges[i]), "to_rad": float(edges[i + 1]), "rms_rad": _rms(r[bins == i])}
                               for i in range(3)],
            "flexion_rms_rad": _rms(r[v > 0]),
            "extension_rms_rad": _rms(r[v <= 0]),
            "by_trial_part_rms_rad": [_rms(r[part == i]) for i in range(3)],
            "whiteness_fraction_outside_band": float(np.mean(white_out)),
            "max_abs_xcorr_with_input": xmax,
        }
    worst = max(report, key=lambda j: report[j]["rms_rad"])
    w = report[worst]
    rng = max(w["by_angle_range"], key=lambda b: b["rms_rad"])
    summary = {
        "channel": worst,
        "angle_range_rad": [rng["from_rad"], rng["to_rad"]],
        "direction": "flexion" if w["flexion_rms_rad"] > w["extension_rms_rad"] else "extension",
        "trial_part": ["start", "middle", "end"][int(np.argmax(w["by_trial_part_rms_rad"]))],
        "white": bool(w["whiteness_fraction_outside_band"] < 0.2),
    }
    return {"channels": report, "concentrates": summary}


def shared_outputs(trials: list[MeasuredTrial]) -> list[str]:
    """The angle channels every trial measures, in the first trial's order."""
    return sorted(set.intersection(*(set(t.angle_rad) for t in trials)), key=list(trials[0].angle_rad).index)


def simulate(model: mujoco.MjModel, exotendons: list[str], effects: list[EffectInstance],
             trials: list[MeasuredTrial], outputs: list[str]) -> list[dict[str, np.ndarray]]:
    """Each trial's simulated angles (sensor readings) on ``model`` with ``effects`` installed."""
    plan = make_plan(model, exotendons, effects)
    return [replay_measured(plan, t, exotendons, outputs).angle_rad for t in trials]


@dataclass(frozen=True, kw_only=True)
class Located:
    """The locate stage's output: the nominal model's replays of the judged trials and where they miss."""
    judged: list[MeasuredTrial]
    judged_on: str
    outputs: list[str]
    nominal: list[dict[str, np.ndarray]]
    where: dict


UNEXERCISED = ("fitting trials (the held-out trials show no gap above the noise floor where these do: "
               "their inputs do not exercise it)")


def locate(model: mujoco.MjModel, exotendons: list[str], known: list[EffectInstance], fit: list[MeasuredTrial],
           held: list[MeasuredTrial], outputs: list[str], judged_on: str | None = None) -> Located:
    """Where the model (with its ``known`` effects) and the judged trials (``held``, or ``fit`` where none
    is given) disagree (:func:`.where.where`); ``judged_on``: why, where the caller says."""
    judged = held or fit
    nominal = simulate(model, exotendons, known, judged, outputs)
    return Located(judged=judged, judged_on=judged_on or ("held-out trials" if held else
                                                          "fitting trials (no --holdout given)"),
                   outputs=outputs, nominal=nominal, where=where(judged, nominal, outputs))
