"""The verify stage of a diagnosis: the nominal and the augmented model replayed on the judged trials
(held-out ones where given), the gap to the measured angles per channel before and after, where the
gap is left (:mod:`.where`) and the verdict: ``explained``, ``ambiguous``, ``none`` or ``partial``
(:func:`verdict_of`)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.ambiguity import alternatives
from fingerexo_cli.workflows.diagnose.selection import EXPLAINED_FACTOR, at_limits
from fingerexo_cli.workflows.diagnose.where import Located, simulate, where


def gap(trials: list[MeasuredTrial], sims: list[dict], outputs: list[str]) -> float:
    """RMS of measured - simulated over ``outputs`` and every sample of ``trials``, rad."""
    sq = np.concatenate([(t.angle_rad[j] - s[j]) ** 2 for t, s in zip(trials, sims) for j in outputs])
    return float(np.sqrt(np.mean(sq)))


@dataclass(frozen=True, kw_only=True)
class Verified:
    """The verify stage's output: the augmented model's replays, the gaps before and after (overall and
    per channel, rad) and where the gap is left."""
    augmented: list[dict[str, np.ndarray]]
    gap_before: float
    gap_after: float
    gap_per_channel_before: dict[str, float]
    gap_per_channel_after: dict[str, float]
    where_after: dict


def verify(model: mujoco.MjModel, exotendons: list[str], known: list[EffectInstance], named: list[EffectInstance],
           located: Located) -> Verified:
    """The model with the ``named`` effects added, against the judged trials."""
    judged, outputs, nominal = located.judged, located.outputs, located.nominal
    augmented = simulate(model, exotendons, known + named, judged, outputs)
    return Verified(augmented=augmented, gap_before=gap(judged, nominal, outputs),
                    gap_after=gap(judged, augmented, outputs),
                    gap_per_channel_before={j: gap(judged, nominal, [j]) for j in outputs},
                    gap_per_channel_after={j: gap(judged, augmented, [j]) for j in outputs},
                    where_after=where(judged, augmented, outputs))


PARTS = ("start", "middle", "end")


def verdict_label(gap_before: dict[str, float], gap_after: dict[str, float], floor_rad: float,
                  effects: list[EffectInstance], distinguishable: bool) -> str:
    """The verdict's one word, from each channel's gap on the judged trials before and after the named
    ``effects`` (rad) and the floor (EXPLAINED_FACTOR x the noise SD): ``none`` when the nominal model is
    within the floor on every channel (nothing to explain, whatever was named); ``partial`` when some
    channel stays above it, or nothing was named, or a named effect's parameter sits on a limit of its
    range (:func:`.selection.at_limits`); else ``explained``, or ``ambiguous`` where some named effect
    was not told from its runner-up. One rule for the report (:func:`verdict_of`) and the matrix."""
    if gap_before and max(gap_before.values()) <= floor_rad:
        return "none"
    if not effects or max(gap_after.values()) > floor_rad or at_limits(effects):
        return "partial"
    return "explained" if distinguishable else "ambiguous"


def verdict_of(report: dict) -> dict:
    """The report's verdict (:func:`verdict_label`) and its reasons. ``explained``: every output channel's
    gap after the augmentation is within EXPLAINED_FACTOR x the sensor-noise floor (``noise_sd_rad``), and
    effects were named, each told from its runner-up and none with a fitted parameter on a limit of its
    range (then ``partial``); ``ambiguous``: the same, but some named effect was not told from its
    runner-up (the alternatives and the trial that would separate them: :mod:`.ambiguity`); ``none``: the
    nominal model is already within it (nothing to explain); ``partial``: some channel stays above it,
    whether or not an effect was named. A partial verdict names the channels, where their residual is
    largest (the third of the trial and of the angle range) and says that no effect of the library
    closes the gap."""
    floor = EXPLAINED_FACTOR * report["noise_sd_rad"]
    above = {j: gap for j, gap in report["gap_per_channel_after"].items() if gap > floor}
    named_effects = [EffectInstance(e["name"], e["location"], e.get("parameters", {})) for e in report["effect"]]
    pinned = at_limits(named_effects)
    # without any effect the augmented model is the nominal one: its gap is the gap before
    before = report.get("gap_per_channel_before") or ({} if named_effects else report["gap_per_channel_after"])
    label = verdict_label(before, report["gap_per_channel_after"], floor, named_effects,
                          report.get("distinguishable", True))
    within = f"every channel's gap is within {EXPLAINED_FACTOR:g} x the noise floor ({np.rad2deg(floor):.3f} deg)"
    if label == "none":
        return {"verdict": "none", "explained_factor": EXPLAINED_FACTOR, "unexplained": [],
                "verdict_reason": within + " without any effect: nothing to explain"
                + (" (the named effects are not needed)" if named_effects else "")}
    if label == "partial" and not above and pinned:
        return {"verdict": "partial", "explained_factor": EXPLAINED_FACTOR, "unexplained": [], "at_limits": pinned,
                "verdict_reason": (f"{within}, but {'; '.join(pinned)}: the fit asks for more "
                                   "than the library's form allows, so what the data show is not this effect "
                                   "as the library has it")}
    if label == "ambiguous":
        rivals = alternatives(report.get("steps", []))
        told = "; ".join(f"{r['named']} from {r['alternative']} ({r['z_behind']:.1f} noise SDs behind): "
                         f"{r['to_tell_apart']}" for r in rivals) or "a named effect from its runner-up"
        return {"verdict": "ambiguous", "explained_factor": EXPLAINED_FACTOR, "unexplained": [],
                "alternatives": rivals, "verdict_reason": f"{within}, but the data do not tell {told}"}
    if label == "explained":
        return {"verdict": "explained", "explained_factor": EXPLAINED_FACTOR, "unexplained": [], "verdict_reason": within}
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
