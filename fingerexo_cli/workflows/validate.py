"""``fingerexo validate FILE``: the checks a command runs before it starts, for every kind of YAML, without
running anything. What it accepts the command runs; what it refuses the command refuses (one line naming
the file and the field, exit code 2).

The kind is told by the file's keys: ``variants`` an experiment, ``variables`` or ``objective`` an
optimisation (and a calibration), ``metrics`` with ``parameters`` a sensitivity study, ``muscles`` with
``data`` a moment-arm fit, ``calibration`` with ``members`` an ensemble, ``trial`` or ``sweep`` a study,
anything else a trial.
"""

from __future__ import annotations

from pathlib import Path

from fingerexo_cli.batch.plan import check_trial_against_model, load_study, load_trial
from fingerexo_cli.config.base import read_yaml
from fingerexo_cli.config.study import is_study_dict
from fingerexo_cli.workflows.ensemble import load_ensemble
from fingerexo_cli.workflows.experiments import plan_experiment
from fingerexo_cli.workflows.fidelity.workflow import check_fit
from fingerexo_cli.workflows.optimise import load_optimization
from fingerexo_cli.workflows.sensitivity import load_sensitivity


def kind_of(data: dict) -> str:
    if "variants" in data:
        return "experiment"
    if "variables" in data or "objective" in data:
        return "optimize"
    if "metrics" in data and "parameters" in data:
        return "sensitivity"
    if "muscles" in data and "data" in data:
        return "fit"
    if "calibration" in data and "members" in data:
        return "ensemble"
    if is_study_dict(data):
        return "study"
    return "trial"


def validate_file(path: Path | str) -> str:
    """Check a YAML as its command would, without running anything (``fingerexo validate``).

    Parameters
    ----------
    path : Path or str
        A trial, study, experiment, optimisation, sensitivity, ensemble or fit YAML (the kind is read from
        its keys).

    Returns
    -------
    str
        A one-line summary: ``ok: N cases`` for a study, ``ok: 1 case`` for a trial, and so on.

    Raises
    ------
    SpecError
        The first problem, naming the file and the field and what is allowed.
    ModelError
        A model the file names is missing or lacks a joint or actuator.

    Examples
    --------
    >>> from fingerexo_cli import validate_file
    >>> validate_file("configs/smoke.yaml")
    'ok: 12 cases'
    """
    path = Path(path)
    kind = kind_of(read_yaml(path))
    if kind == "experiment":
        _, _, trials = plan_experiment(path)
        return f"ok: experiment, {len(trials) - 1} variant{'s' if len(trials) != 2 else ''} and the baseline"
    if kind == "optimize":
        plan = load_optimization(path)
        return f"ok: optimisation, {len(plan.spec.variables)} variables, {plan.spec.n_trials} evaluations"
    if kind == "sensitivity":
        plan = load_sensitivity(path)
        return f"ok: sensitivity, {len(plan.points)} Morris points"
    if kind == "ensemble":
        plan = load_ensemble(path)
        return f"ok: ensemble, {plan.spec.members} members of {plan.calibration.name}"
    if kind == "fit":
        cfg, _, _, points = check_fit(path)
        return f"ok: moment-arm fit, {len(cfg.muscles)} muscles, {len(points)} data points"
    if kind == "study":
        n = len(load_study(path).cases)
        return f"ok: {n} case{'s' if n != 1 else ''}"
    check_trial_against_model(load_trial(path), str(path))
    return "ok: 1 case"
