"""fingerexo command line: parse, call one library function, print. Input errors -> one line, exit 2."""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from fingerexo_cli.errors import FingerexoError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Virtual prototyping of a hand exoskeleton: coupled finger-exoskeleton MuJoCo model + CMC.")
console = Console()
err_console = Console(stderr=True)
REPO_ROOT = Path(__file__).resolve().parents[1]


def clean_errors(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except FingerexoError as exc:
            err_console.print(f"error: {exc}", markup=False, highlight=False, soft_wrap=True)
            raise typer.Exit(code=2)
    return wrapper


SUMMARY_KEYS = ("status", "reason", "finger_angle_error_deg", "exo_angle_metric_deg", "joint_reaction_N",
                "reserve_ratio", "sim_s", "wall_s", "build_s")


def _summary_table(metrics: dict, title: str) -> Table:
    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    keys = [k for k in SUMMARY_KEYS if k in metrics]
    keys += sorted(k for k in metrics if k.startswith(("rms_deg_", "mean_force_N_")))
    for key in keys:
        value = metrics[key]
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    return table


@app.command()
@clean_errors
def run(config: Path = typer.Argument(..., help="trial YAML (model, k1-k4, trajectory, CMC settings)"),
        set_: list[str] = typer.Option([], "--set", help="override a field: KEY=VALUE (dotted keys)"),
        out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/<config name>)")):
    """Run one CMC trial; write metrics.parquet, series.h5 and manifest.json."""
    from fingerexo_cli.runner import run_trial_to_folder

    out = out or REPO_ROOT / "results" / config.stem
    metrics = run_trial_to_folder(config, set_, out)
    console.print(_summary_table(metrics, f"{config.name} -> {out}"))


@app.command()
@clean_errors
def experiment(name: Optional[str] = typer.Argument(None, help="experiment name (configs/experiments/NAME.yaml)"),
               out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/experiments/NAME)"),
               list_: bool = typer.Option(False, "--list", help="list the shipped experiments")):
    """Run a virtual experiment: healthy baseline vs impaired variant(s), Eq. 7-9 table, hypothesis."""
    from fingerexo_cli.experiments import HYPOTHESES, list_experiments, run_experiment

    if list_ or name is None:
        for item in list_experiments():
            console.print(item)
        return
    out = out or REPO_ROOT / "results" / "experiments" / name
    result = run_experiment(name, out)
    table = Table(title=f"{name}: hypothesis ({result.hypothesis}) {HYPOTHESES[result.hypothesis]}")
    columns = ("eq7_muscle_force_change_N", "eq7_muscle_force_change_pct", "eq7_exotendon_force_change_N",
               "eq7_exotendon_force_change_pct", "eq8_muscle_excitation_change", "active_muscle_force_N",
               "eq9_rms_deg_mcp", "eq9_rms_deg_pip", "eq9_rms_deg_dip", "bound_active_frac", "no_op", "status")
    table.add_column("quantity")
    for row in result.comparison:
        table.add_column(row["variant"], justify="right")
    for column in columns:
        values = [row.get(column) for row in result.comparison]
        table.add_row(column, *[f"{v:.4g}" if isinstance(v, float) else str(v) for v in values])
    console.print(table)
    verdict = "holds" if result.holds else "does NOT hold"
    console.print(f"hypothesis ({result.hypothesis}) {verdict} on this model; results in {out}")
    for note in result.notes:
        console.print(f"note: {note}")


@app.command("build-models")
@clean_errors
def build_models(out: Path = typer.Option(REPO_ROOT / "models", "--out", help="folder for the MJCF files")):
    """Regenerate models/finger.xml and models/finger_exo.xml from the parameter tables."""
    from fingerexo_cli.model.generate import write_models

    for path in write_models(out):
        console.print(f"wrote {path}")


@app.command()
@clean_errors
def render(model: Path = typer.Argument(REPO_ROOT / "models" / "finger_exo.xml", help="MJCF model"),
           out: Path = typer.Option(REPO_ROOT / "models" / "finger_exo.png", "--out", help="PNG (still) or GIF"),
           series: Optional[Path] = typer.Option(None, "--series", help="series.h5 of a trial: animate it (GIF)"),
           width: int = typer.Option(640, "--width"), height: int = typer.Option(480, "--height")):
    """Render the model offscreen (MUJOCO_GL=osmesa or egl): a still, or an animation of a trial."""
    from fingerexo_cli.render import render_animation, render_still

    if series is None:
        render_still(model, out, width, height)
    else:
        render_animation(model, series, out, width, height)
    console.print(f"wrote {out}")


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
