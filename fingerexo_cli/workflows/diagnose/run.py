"""``fingerexo diagnose``: measured trials in, the named effect, the augmented model and a report out.

Outputs in ``out_dir``: ``report.json`` (``effect``: a list of ``{name, location, parameters}``, empty
for none; ``gap_before``/``gap_after``: RMS over the held-out output channels, rad; ``candidates``:
every one tried; plus ``where``, ``runner_up``, ``distinguishable``, ``uncertainty``, ``timing_s``),
``model_augmented.xml`` (+ ``.yaml``) and ``report.png`` (measured vs nominal vs augmented).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import mujoco
import numpy as np

from fingerexo_cli.errors import DataError
from fingerexo_cli.io.measured import MeasuredTrial, read_measured
from fingerexo_cli.io.store import committed_folder, final_path, write_text
from fingerexo_cli.model.augment import listed_effects, write_augmented
from fingerexo_cli.model.build import load_model
from fingerexo_cli.model.effects import make_plan
from fingerexo_cli.workflows.diagnose.ambiguity import alternatives
from fingerexo_cli.workflows.diagnose.transmission import fit_transmission
from fingerexo_cli.names import EXOTENDONS
from fingerexo_cli.workflows.diagnose.identify import EXPLAINED_FACTOR, Diagnosis, diagnose
from fingerexo_cli.workflows.diagnose.replay import replay_measured
from fingerexo_cli.workflows.diagnose.where import where
from fingerexo_cli.viz.diagnosis_plots import plot_report

from fingerexo_cli.model.index import named


def exotendons_of(model: mujoco.MjModel) -> list[str]:
    names = set(named(model).actuator_names)
    return [n for n in EXOTENDONS if n in names]


def _simulate(model, exotendons, effects, trials, outputs) -> list[dict[str, np.ndarray]]:
    plan = make_plan(model, exotendons, effects)
    return [replay_measured(plan, t, exotendons, outputs).angle_rad for t in trials]


def _gap(trials: list[MeasuredTrial], sims: list[dict], outputs: list[str]) -> float:
    sq = np.concatenate([(t.angle_rad[j] - s[j]) ** 2 for t, s in zip(trials, sims) for j in outputs])
    return float(np.sqrt(np.mean(sq)))


def run_diagnose(model_path: Path, measured: list[Path], holdout: list[Path], out_dir: Path,
                 workers: int | None = None, progress=None) -> dict:
    start = time.perf_counter()
    model_path = Path(model_path)
    model = load_model(model_path)
    exotendons = exotendons_of(model)
    if not measured:
        raise DataError("diagnose: give at least one --measured FILE")
    fit = [read_measured(p, model, exotendons) for p in measured]
    held = [read_measured(p, model, exotendons) for p in holdout]
    with committed_folder(out_dir, "diagnose") as out_dir:
        _, known = listed_effects(model)          # a model augmented before: its listed effects are part of it
        d: Diagnosis = diagnose(model, exotendons, fit, held, workers=workers, progress=progress, base=known)
        judged = held or fit
        nominal = _simulate(model, exotendons, known, judged, d.outputs)
        augmented = _simulate(model, exotendons, known + d.effects, judged, d.outputs)
        xml_path, yaml_path = write_augmented(model_path, model, exotendons, d.effects, out_dir)
        report = {
            "effect": [e.as_dict() for e in d.effects],
            "uncertainty": d.sd,
            "gap_before": _gap(judged, nominal, d.outputs),
            "gap_after": _gap(judged, augmented, d.outputs),
            "gap_judged_on": "held-out trials" if held else "fitting trials (no --holdout given)",
            "gap_per_channel_before": {j: _gap(judged, nominal, [j]) for j in d.outputs},
            "gap_per_channel_after": {j: _gap(judged, augmented, [j]) for j in d.outputs},
            "runner_up": d.runner_up,
            "distinguishable": d.distinguishable,
            "noise_sd_rad": d.noise_sd_rad,
            "noise": d.noise,
            "form_selection": d.forms,
            "transmission": fit_transmission(model, exotendons, fit + held),
            "candidates": d.candidates,
            "steps": d.steps,
            "where": where(judged, nominal, d.outputs),
            "where_after": where(judged, augmented, d.outputs),
            "model_augmented": [str(final_path(xml_path)), str(final_path(yaml_path))],
            "measured": [str(p) for p in measured],
            "holdout": [str(p) for p in holdout],
            "timing_s": d.timing_s | {"total_with_io": time.perf_counter() - start},
        }
        report.update(verdict_of(report))
        write_text(out_dir / "report.json", json.dumps(report, indent=2, default=float))
        plot_report(judged[0], nominal[0], augmented[0], d.outputs, report, out_dir / "report.png")
        return report


PARTS = ("start", "middle", "end")


def verdict_of(report: dict) -> dict:
    """``explained``: every output channel's gap after the augmentation is within EXPLAINED_FACTOR x the
    sensor-noise floor (``noise_sd_rad``), and effects were named, each told from its runner-up;
    ``ambiguous``: the same, but some named effect was not told from its runner-up (the alternatives and
    the trial that would separate them: :mod:`.ambiguity`); ``none``: the nominal model is already within
    it (nothing to explain); ``partial``: some channel stays above it, whether or not an effect was
    named. A partial verdict names the channels, where their residual is largest (the third of the trial
    and of the angle range) and says that no effect of the library closes the gap."""
    floor = EXPLAINED_FACTOR * report["noise_sd_rad"]
    above = {j: gap for j, gap in report["gap_per_channel_after"].items() if gap > floor}
    if not above and report["effect"] and not report.get("distinguishable", True):
        rivals = alternatives(report.get("steps", []))
        told = "; ".join(f"{r['named']} from {r['alternative']} ({r['z_behind']:.1f} noise SDs behind): "
                         f"{r['to_tell_apart']}" for r in rivals) or "a named effect from its runner-up"
        return {"verdict": "ambiguous", "explained_factor": EXPLAINED_FACTOR, "unexplained": [],
                "alternatives": rivals,
                "verdict_reason": (f"every channel's gap is within {EXPLAINED_FACTOR:g} x the noise floor "
                                   f"({np.rad2deg(floor):.3f} deg), but the data do not tell {told}")}
    if not above:
        verdict = "explained" if report["effect"] else "none"
        return {"verdict": verdict, "explained_factor": EXPLAINED_FACTOR, "unexplained": [],
                "verdict_reason": (f"every channel's gap is within {EXPLAINED_FACTOR:g} x the noise floor "
                                   f"({np.rad2deg(floor):.3f} deg)" + ("" if report["effect"] else
                                                                       " without any effect: nothing to explain"))}
    unexplained = []
    for j, gap in sorted(above.items(), key=lambda item: -item[1]):
        w = report["where_after"]["channels"][j]
        part = PARTS[int(np.argmax(w["by_trial_part_rms_rad"]))]
        band = max(w["by_angle_range"], key=lambda b: b["rms_rad"])
        unexplained.append({"channel": j, "gap_rad": gap, "noise_floor_rad": floor, "worst_trial_part": part,
                            "worst_angle_range_rad": [band["from_rad"], band["to_rad"]]})
    named = ", ".join(f"{e['name']} at {e['location']}" for e in report["effect"]) or "no effect"
    reason = (f"the gap stays above {EXPLAINED_FACTOR:g} x the noise floor ({np.rad2deg(floor):.3f} deg) on "
              + ", ".join(f"{u['channel']} ({np.rad2deg(u['gap_rad']):.3f} deg, worst in the {u['worst_trial_part']} "
                          f"of the trial)" for u in unexplained)
              + f" after {named}: no effect of the library closes it")
    return {"verdict": "partial", "explained_factor": EXPLAINED_FACTOR, "unexplained": unexplained,
            "verdict_reason": reason}
