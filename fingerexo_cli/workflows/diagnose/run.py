"""``fingerexo diagnose``: measured trials in, the named effect, the augmented model and a report out.

One staged pipeline, each stage a module that takes values and returns a typed one:

    locate (:mod:`.where`: ``Located``) -> screen (:mod:`.screen`: ``ScreenResult``) -> fit (:mod:`.fit`:
    ``Candidate``) -> select (:mod:`.selection`), strung together by the search (:mod:`.identify`:
    ``Diagnosis``) -> augment (:func:`fingerexo_cli.model.augment.write_augmented`: the MJCF) -> verify
    (:mod:`.verify`: ``Verified`` and the verdict)

Locate replays the nominal model on the trials the search was judged on, which the search decides (the
fitting trials where the held-out ones do not exercise the gap): it runs after the search, once.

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

from fingerexo_cli.errors import DataError
from fingerexo_cli.io.measured import read_measured
from fingerexo_cli.io.store import committed_folder, final_path, write_text
from fingerexo_cli.model.augment import listed_effects, write_augmented
from fingerexo_cli.model.build import load_model
from fingerexo_cli.model.index import named
from fingerexo_cli.names import EXOTENDONS
from fingerexo_cli.viz.diagnosis_plots import plot_report
from fingerexo_cli.workflows.diagnose.identify import Diagnosis, diagnose
from fingerexo_cli.workflows.diagnose.selection import EXPLAINED_FACTOR
from fingerexo_cli.workflows.diagnose.transmission import fit_transmission
from fingerexo_cli.workflows.diagnose.verify import Verified, verdict_of, verify
from fingerexo_cli.workflows.diagnose.where import UNEXERCISED, Located, locate

__all__ = ["EXPLAINED_FACTOR", "exotendons_of", "run_diagnose", "verdict_of"]


def exotendons_of(model: mujoco.MjModel) -> list[str]:
    names = set(named(model).actuator_names)
    return [n for n in EXOTENDONS if n in names]


def run_diagnose(model_path: Path, measured: list[Path], holdout: list[Path], out_dir: Path,
                 workers: int | None = None, progress=None) -> dict:
    """The discrepancy workflow (``fingerexo diagnose``): where a model and measured trials disagree, which
    effect of the library is missing, the augmented model, and whether the gap shrinks on held-out trials.

    Locate (the joints and phases where the replay misses the measured angles) -> screen the effect library
    -> fit the candidates on the fitting trials -> select on the held-out trials (paired z, the simplest
    form that explains) -> augment the model -> verify (the gap before and after, against the noise
    floor). Writes ``out_dir/report.json``, ``out_dir/model_augmented.xml`` (+ ``.yaml``) and
    ``out_dir/report.png``.

    Parameters
    ----------
    model_path : Path
        MJCF model of the finger with its device (exotendons).
    measured : list of Path
        Fitting trials (CSV or Parquet: ``time`` in s, ``force_<TFD|TFP|TE>`` in N, ``q_<joint>`` in rad).
    holdout : list of Path
        Held-out trials the selection and the verdict are judged on (may be empty: then the fitting ones).
    out_dir : Path
        Output folder.
    workers : int, optional
        Processes for the fits (default: ``os.cpu_count()``).
    progress : callable, optional
        Receives progress messages.

    Returns
    -------
    dict
        The report (as ``report.json``): ``effect`` (each named effect, its location and fitted
        parameters), ``uncertainty``, ``gap_before`` / ``gap_after`` (RMS angle gap, rad),
        ``runner_up``, ``distinguishable``, ``noise_sd_rad``, ``verdict`` (``explained`` / ``partial`` /
        ``none``) with its reason, and the run time.

    Raises
    ------
    DataError
        No measured trial, or a trial file that is missing, malformed, or lacks the model's channels.
    ModelError
        The model has no exotendons to drive the replay.
    OutputError
        ``out_dir`` unusable or held by another run.

    Examples
    --------
    >>> from fingerexo_cli import run_diagnose
    >>> # measured trials: your own, or synthetic ones (`fingerexo synth --out data/a.csv --seed 1`, b, c alike)
    >>> report = run_diagnose("models/finger_exo.xml", ["data/a.csv", "data/b.csv"], ["data/c.csv"],
    ...                       "results/diagnose", workers=2)           # under if __name__ == "__main__"
    >>> report["verdict"] in ("explained", "partial", "none")
    True
    """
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
        # located on the trials the diagnosis was judged on: the fitting ones where the held-out ones
        # do not exercise the gap
        located: Located = (locate(model, exotendons, known, fit, [], d.outputs, judged_on=UNEXERCISED)
                            if d.heldout_unexercised else locate(model, exotendons, known, fit, held, d.outputs))
        xml_path, yaml_path = write_augmented(model_path, model, exotendons, d.effects, out_dir)
        checked: Verified = verify(model, exotendons, known, d.effects, located)
        report = {
            "effect": [e.as_dict() for e in d.effects],
            "uncertainty": d.sd,
            "gap_before": checked.gap_before,
            "gap_after": checked.gap_after,
            "gap_judged_on": located.judged_on,
            "gap_per_channel_before": checked.gap_per_channel_before,
            "gap_per_channel_after": checked.gap_per_channel_after,
            "runner_up": d.runner_up,
            "distinguishable": d.distinguishable,
            "noise_sd_rad": d.noise_sd_rad,
            "noise": d.noise,
            "form_selection": d.forms,
            "transmission": fit_transmission(model, exotendons, fit + held),
            "candidates": d.candidates,
            "steps": d.steps,
            "where": located.where,
            "where_after": checked.where_after,
            "model_augmented": [str(final_path(xml_path)), str(final_path(yaml_path))],
            "measured": [str(p) for p in measured],
            "holdout": [str(p) for p in holdout],
            "timing_s": d.timing_s | {"total_with_io": time.perf_counter() - start},
        }
        report.update(verdict_of(report))
        write_text(out_dir / "report.json", json.dumps(report, indent=2, default=float))
        plot_report(located.judged[0], located.nominal[0], checked.augmented[0], d.outputs, report,
                    out_dir / "report.png")
        return report
