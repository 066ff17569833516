"""Run trials and write their results. (Studies: sweeps over cases, executors, resume.)"""

from __future__ import annotations

from pathlib import Path

from fingerexo_cli.batch.plan import check_trial_against_model, load_trial
from fingerexo_cli.io.opensim import write_trial_sto
from fingerexo_cli.io.store import committed_folder, write_manifest, write_series, write_table
from fingerexo_cli.sim.trial import run_trial


def run_trial_to_folder(config: Path, overrides: list[str], out: Path, sto: bool = False) -> dict:
    """``fingerexo run``: one trial into a results folder.

    Writes ``out/metrics.parquet`` (one row), ``out/series.h5`` and ``out/manifest.json`` (the spec as run,
    package versions, git revision, model SHA-256); with ``sto`` also the OpenSim storage files
    ``states.sto``, ``controls.sto`` and ``actuator_forces.sto``. The folder is replaced only when the
    trial has finished (an earlier result survives a failure).

    Parameters
    ----------
    config : Path
        Trial YAML.
    overrides : list of str
        Dotted ``KEY=VALUE`` edits (``--set``), e.g. ``["k3=600"]``.
    out : Path
        Output folder.
    sto : bool, default False
        Also write the OpenSim storage files.

    Returns
    -------
    dict
        The trial's metrics (as :func:`run_trial`'s ``metrics``).

    Raises
    ------
    SpecError
        Bad trial YAML or override.
    ModelError
        The model cannot be built for the trial.
    OutputError
        ``out`` is a file, not writable, full, or held by another run.

    Examples
    --------
    >>> from fingerexo_cli import run_trial_to_folder
    >>> metrics = run_trial_to_folder("configs/healthy.yaml", ["trajectory.duration_s=1"], "results/healthy_1s")
    >>> metrics["status"]
    'ok'
    """
    spec = load_trial(config, overrides)
    check_trial_against_model(spec, str(config))          # every input error before the folder is touched
    with committed_folder(out, "run") as out:
        result = run_trial(spec, source=str(config))
        write_table(out / "metrics.parquet", [result.metrics])
        write_series(out / "series.h5", {"": (result.series, result.attrs)})
        if sto:
            write_trial_sto(out, result.series, result.attrs, spec.model, spec.cmc.reserve_torque_Nm)
        write_manifest(out / "manifest.json", result.spec.model_dump(mode="json"),
                       {"config": str(config), "overrides": list(overrides)})
    return result.metrics
