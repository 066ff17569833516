"""fingerexo command line: parse, call one library function, print. Input errors -> one line, exit 2."""

from __future__ import annotations

import functools
import json
import signal
import sys
import threading
from enum import Enum
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from fingerexo_cli.errors import FingerexoError, ModelError, SpecError
from fingerexo_cli.names import ExecutorKind, SeriesMode
from fingerexo_cli.paths import DEFAULT_MODEL, REPO_ROOT

RESULTS = Path("results")      # default output folders: under the current directory

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Virtual prototyping of a hand exoskeleton: coupled finger-exoskeleton MuJoCo model + CMC.")
console = Console()
err_console = Console(stderr=True)


def _print_version(value: bool) -> None:
    if value:
        from fingerexo_cli.io.store import package_versions

        versions = package_versions()
        typer.echo(f"fingerexo {versions.pop('fingerexo')}")
        typer.echo("  " + "  ".join(f"{name} {v}" for name, v in versions.items()))
        raise typer.Exit()


@app.callback()
def root(version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                      help="print the version and exit")) -> None:
    """Virtual prototyping of a hand exoskeleton: coupled finger-exoskeleton MuJoCo model + CMC."""
    sys.unraisablehook = _deliver_swallowed_interrupt
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, _interrupt)


_TERMINATED: list[int] = []
_STOPPING: list[bool] = []          # set by _stopped: the one line is out, the exit code decided
_SIGNALLED: list[int] = []          # a Ctrl-C or SIGTERM reached this process: the command is stopping


def _interrupt(signum, frame):
    """Python's Ctrl-C (KeyboardInterrupt), remembered: one that lands inside a C extension's import
    comes out as ``ImportError: initialization failed``, which is then the stop, not a crash."""
    _SIGNALLED.append(signum)
    raise KeyboardInterrupt


def _terminate(signum, frame):
    """SIGTERM (a scheduler's stop, ``kill``) stops a command as Ctrl-C does (a sweep flushes what
    finished; files are whole), and the command exits 143 instead of 130."""
    _TERMINATED.append(signum)
    _SIGNALLED.append(signum)
    signal.raise_signal(signal.SIGINT)


def _stopped(command: str, detail: str) -> typer.Exit:
    """The one line and the exit code of a stopped command: 130 after Ctrl-C, 143 after SIGTERM. The
    command is stopping: a straggler signal (a second one from the process group, a deferred Ctrl-C
    re-delivered, the re-delivery timer of a swallowed one) must not turn the exit into a kill by SIGINT."""
    _STOPPING.append(True)
    if threading.current_thread() is threading.main_thread():
        if hasattr(signal, "setitimer"):
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, signal.SIG_IGN)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    _forget_unhandled_interrupt()
    word, code = ("terminated", 143) if _TERMINATED else ("interrupted", 130)
    err_console.print(f"{word}: {detail}", markup=False, highlight=False, soft_wrap=True)
    return typer.Exit(code=code)


def _forget_unhandled_interrupt() -> None:
    """Clear CPython's "unhandled Ctrl-C" flag, which makes the interpreter end the process by SIGINT at exit
    whatever exit code it was given (``Py_RunMain``). A KeyboardInterrupt that leaves code run through the
    C API's ``PyRun_String`` sets it, and MuJoCo's bindings (``mujoco._callbacks``, the one installed
    extension that calls it) run Python source so as they are imported: a Ctrl-C that cut that import made
    a stopped sweep exit -2 after its one line (the flag read at the stop was set in each of the 4 of 40
    such runs, clear in the 36 that exited 130). The stop has handled that Ctrl-C; an empty statement run
    the same way clears the flag (every such run resets it first)."""
    try:
        import ctypes

        ctypes.pythonapi.PyRun_SimpleString(b"pass")
    except (ImportError, AttributeError, OSError):     # an interpreter without CPython's C API
        pass


def _deliver_swallowed_interrupt(unraisable) -> None:
    """A Ctrl-C that lands in a finaliser or weakref callback is printed and dropped by Python; deliver it
    again to the main thread, so that every Ctrl-C stops the command."""
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and _STOPPING:
        return                          # the command is already stopping (an exit handler caught the signal)
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and hasattr(signal, "setitimer"):
        signal.signal(signal.SIGALRM, _raise_interrupt)
        signal.setitimer(signal.ITIMER_REAL, 0.01)     # again in 10 ms, from wherever the program then is
        return
    sys.__unraisablehook__(unraisable)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def clean_errors(fn):
    """Input and output errors -> one line, exit 2; Ctrl-C -> one line, exit 130. Every file is written
    whole (temp + rename) and output folders are unlocked on the way out, so an interrupted command leaves
    the files it finished and none half-written."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except FingerexoError as exc:
            err_console.print(f"error: {exc}", markup=False, highlight=False, soft_wrap=True)
            raise typer.Exit(code=2)
        except KeyboardInterrupt:
            command = fn.__name__.replace("_", "-")
            raise _stopped(command, f"fingerexo {command} stopped; files it finished are kept, none is "
                                    "half-written")
        except Exception:
            if not _SIGNALLED:
                raise
            command = fn.__name__.replace("_", "-")     # the stop, surfacing as another error (an import it cut)
            raise _stopped(command, f"fingerexo {command} stopped; files it finished are kept, none is "
                                    "half-written")
    return wrapper


SUMMARY_KEYS = ("status", "reason", "finger_angle_error_deg", "exo_angle_metric_deg", "joint_reaction_N",
                "reserve_ratio", "sim_s", "wall_s", "build_s")


def _summary_table(metrics: dict, title: str) -> Table:
    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    keys = [k for k in SUMMARY_KEYS if k in metrics]
    keys += sorted(k for k in metrics if k.startswith(("rms_deg_", "mean_force_N_", "mean_torque_Nm_")))
    for key in keys:
        value = metrics[key]
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    return table


@app.command()
@clean_errors
def run(config: Path = typer.Argument(..., help="trial YAML (model, k1-k4, trajectory, CMC settings)"),
        set_: list[str] = typer.Option([], "--set", help="override a field: KEY=VALUE (dotted keys)"),
        out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/<config name>)"),
        sto: bool = typer.Option(False, "--sto",
                                 help="also write OpenSim states.sto, controls.sto, actuator_forces.sto")):
    """Run one CMC trial; write metrics.parquet, series.h5 and manifest.json (--sto: OpenSim .sto too).

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo run configs/healthy.yaml --set k3=600 --out results/k3_600
    """
    from fingerexo_cli.batch.single import run_trial_to_folder

    out = out or RESULTS / config.stem
    metrics = run_trial_to_folder(config, set_, out, sto=sto)
    console.print(_summary_table(metrics, f"{config.name} -> {out}"))


@app.command()
@clean_errors
def experiment(name: Optional[str] = typer.Argument(None, help="experiment name (configs/experiments/NAME.yaml)"),
               out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/experiments/NAME)"),
               list_: bool = typer.Option(False, "--list", help="list the shipped experiments")):
    """Run a virtual experiment: healthy baseline vs impaired variant(s), Eq. 7-9 table, hypothesis.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo experiment weak_fdsi  (fingerexo experiment --list names them)
    """
    from fingerexo_cli.config.experiment import HYPOTHESES
    from fingerexo_cli.workflows.experiments import list_experiments, run_experiment

    if list_ or name is None:
        for item in list_experiments():
            console.print(item)
        return
    out = out or RESULTS / "experiments" / name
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


@app.command()
@clean_errors
def plot(folder: Path = typer.Argument(..., help="results folder of fingerexo run, sweep, experiment or optimize"),
         case: list[str] = typer.Option([], "--case", help="case id or variant to plot as time series"),
         out: Optional[Path] = typer.Option(None, "--out", help="folder for the PNGs (default FOLDER/plots)"),
         x: Optional[str] = typer.Option(None, "--x", help="swept parameter on the heatmaps' x axis"),
         y: Optional[str] = typer.Option(None, "--y", help="swept parameter on the y axis (the rest: facets)"),
         metric: list[str] = typer.Option([], "--metric", help="metric column to map (repeatable; default "
                                                              "the paper's Eq. 4-6 metrics)"),
         actuator: list[str] = typer.Option([], "--actuator", help="joint or actuator to draw in the time "
                                                                  "series (repeatable; default the top ones)"),
         top: int = typer.Option(10, "--top", min=1, help="at most this many lines per time-series panel")):
    """Plot stored results: heatmaps of metrics over two swept parameters (k3 x k4 per (k1, k2): Figs 8, 9,
    11, 14), and time series.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo plot results/stiffness --metric finger_angle_error_deg
    """
    from fingerexo_cli.viz.report import plot_results

    for path in plot_results(folder, case or None, out, x=x, y=y, metrics=metric or None,
                             select=actuator or None, top=top):
        console.print(f"wrote {path}")


@app.command()
@clean_errors
def synth(out: Optional[Path] = typer.Option(None, "--out", help="measured-trial file to write (.csv or .parquet)"),
          model: Path = typer.Option(DEFAULT_MODEL, "--model", help="MJCF model"),
          effect: list[str] = typer.Option([], "--effect", help="hidden effect to add (repeatable; see --list-effects)"),
          location: list[str] = typer.Option([], "--location", help="where each --effect acts (one per --effect)"),
          param: list[str] = typer.Option([], "--param", help="KEY=VALUE, or EFFECT.KEY=VALUE (repeatable)"),
          noise_deg: float = typer.Option(0.0, "--noise-deg", help="sensor noise on the angles (SD, deg)", min=0),
          noise_cutoff_hz: Optional[float] = typer.Option(None, "--noise-cutoff-hz", min=0.1, max=1000,
                                                          help="low-pass the noise here (an encoder's filter), Hz"),
          drift_deg: float = typer.Option(0.0, "--drift-deg", min=0, max=90, help="slow sensor drift (SD, deg)"),
          load_cell_noise_n: Optional[float] = typer.Option(None, "--load-cell-noise-n", min=0, max=100,
                                                            help="also write the finger-side tension a load "
                                                                 "cell reads (force_finger_<EXO>), with this noise SD, N"),
          seed: int = typer.Option(0, "--seed", help="seed of the input multisines and the noise"),
          input_design: str = typer.Option("auto", "--input", help="input tensions: poses (along postures where the "
                                           "finger holds still under constant tensions), multisine, staircase "
                                           "(levels held 1 s, joined by ramps at two speeds); auto: poses where "
                                           "the model's finger has such a path, multisine otherwise"),
          duration_s: float = typer.Option(10.0, "--duration-s", help="trial length, s (0.1-600)", min=0.1, max=600),
          rate_hz: float = typer.Option(100.0, "--rate-hz", help="sample rate, Hz (1-10000, at most the model's "
                                        "simulation rate)", min=1, max=10_000),
          settle_s: Optional[float] = typer.Option(None, "--settle-s", min=0, max=60, help="seconds the finger first "
                                                   "settles under the first tensions, unrecorded, so the trial "
                                                   "starts at rest (default: 1 with poses, 0 otherwise)"),
          noise_seed: Optional[int] = typer.Option(None, "--noise-seed", help="draw the noise apart from the inputs: "
                                                   "trials of one --seed and other noise seeds repeat one input"),
          list_effects: bool = typer.Option(False, "--list-effects", help="print the effect library and exit")):
    """Write a synthetic measured trial: multisine exotendon tensions, the model (with hidden effects) and noise.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo synth --out data/trial.csv --effect joint_damping --location mcp --seed 1
    """
    from fingerexo_cli.model.effects import parse_effects
    from fingerexo_cli.io.measured import write_measured
    from fingerexo_cli.workflows.diagnose.run import exotendons_of
    from fingerexo_cli.workflows.diagnose.poses import NoStablePath
    from fingerexo_cli.workflows.diagnose.synth import INPUTS, synthesize
    from fingerexo_cli.model.build import load_model

    built = load_model(model)
    exotendons = exotendons_of(built)
    if list_effects:
        from fingerexo_cli.model.augment import effect_library_table
        table = Table(title="effect library")
        for column in ("effect", "location", "parameters (unit, bounds)", "what"):
            table.add_column(column)
        for row in effect_library_table():
            table.add_row(row["name"], row["location"], "; ".join(
                f"{k} ({v['unit']}, {v['bounds'][0]:g}..{v['bounds'][1]:g})" for k, v in row["parameters"].items()),
                row["description"])
        console.print(table)
        raise typer.Exit()
    if out is None:
        raise SpecError("synth: option '--out' is required (a .csv or .parquet file)")
    if not exotendons:
        raise ModelError(f"--model {model}: the model has no exotendon actuator (TFD, TFP, TE): no cable to drive")
    if input_design not in INPUTS + ("auto",):
        raise SpecError(f"--input: '{input_design}' is not an input design (allowed: auto, {', '.join(INPUTS)})")
    hidden = parse_effects(effect, location, param, built, exotendons)
    if rate_hz * built.opt.timestep > 1.0 + 1e-9:
        raise SpecError(f"--rate-hz {rate_hz:g}: above the model's simulation rate ({1 / built.opt.timestep:g} Hz)")
    if noise_cutoff_hz is not None and noise_cutoff_hz >= rate_hz / 2:
        raise SpecError(f"--noise-cutoff-hz {noise_cutoff_hz:g}: must be below half the sample rate ({rate_hz / 2:g} Hz)")

    def synthesized(design: str):
        return synthesize(built, exotendons, duration_s=duration_s, rate_hz=rate_hz, noise_deg=noise_deg, seed=seed,
                          effects=hidden, noise_cutoff_hz=noise_cutoff_hz, drift_deg=drift_deg,
                          load_cell_noise_N=load_cell_noise_n, input_design=design,
                          settle_s=settle_s if settle_s is not None else (1.0 if design == "poses" else 0.0),
                          noise_seed=noise_seed)

    design, why = ("poses" if input_design == "auto" else input_design), ""
    try:
        trial = synthesized(design)
    except NoStablePath as error:
        if input_design != "auto":
            raise ModelError(f"--model {model}: --input poses: {error}") from None
        design, why = "multisine", f" ({error})"
        trial = synthesized(design)
    named = ", ".join(f"{e.name} at {e.location}" for e in hidden) or "no hidden effect"
    settled = settle_s if settle_s is not None else (1.0 if design == "poses" else 0.0)
    console.print(f"wrote {write_measured(out, trial)} ({len(trial.time_s)} samples; {named}; "
                  f"inputs {design}{why}, settled {settled:g} s)")


@app.command()
@clean_errors
def diagnose(model: Path = typer.Option(DEFAULT_MODEL, "--model", help="MJCF model"),
             measured: list[Path] = typer.Option(..., "--measured", help="measured trial to fit (repeatable)"),
             holdout: list[Path] = typer.Option([], "--holdout", help="held-out trial to judge on (repeatable)"),
             out: Path = typer.Option(RESULTS / "diagnose", "--out", help="output folder"),
             workers: Optional[int] = typer.Option(None, "--workers", help="processes for the refinement fits", min=1)):
    """Find where the model and the measured trials disagree, name the missing effect, write the augmented model.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo diagnose --measured data/a.csv --measured data/b.csv --holdout data/c.csv
    """
    from rich.progress import Progress

    from fingerexo_cli.workflows.diagnose.run import run_diagnose

    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("screening and fitting candidate effects", total=None)
        report = run_diagnose(model, list(measured), list(holdout), out, workers,
                              progress=lambda step, n: bar.update(task, description=f"step {step + 1}: {n} candidates refined"))
    where = report["where"]["concentrates"]
    table = Table(title=f"diagnosis ({report['gap_judged_on']}): {report['verdict'].upper()}")
    for column in ("", "value"):
        table.add_column(column)
    table.add_row("gap concentrates in", f"{where['channel']}, {where['direction']}, "
                  f"{np.rad2deg(where['angle_range_rad'][0]):.0f}..{np.rad2deg(where['angle_range_rad'][1]):.0f} deg, "
                  f"{where['trial_part']} of the trial; residual {'white' if where['white'] else 'not white'}")
    if report["effect"]:
        for e, sd in zip(report["effect"], report["uncertainty"]):
            params = ", ".join(f"{k} = {v:.4g} +- {sd.get(k, float('nan')):.2g}" for k, v in e["parameters"].items())
            label = {"explained": "named", "ambiguous": "one of several that fit (see below)"}.get(
                report["verdict"], "best candidate (does not explain the data)")
            table.add_row(label, f"{e['name']} at {e['location']}: {params}")
    else:
        table.add_row("named", "none (no candidate lowers the held-out error significantly)")
    named_steps = [s for s in report["steps"] if s.get("significant") and s.get("runner_up")]
    for s in named_steps:
        r = s["runner_up"]
        verdict = "distinguishable" if s["distinguishable"] else "NOT distinguishable within the noise"
        label = "runner-up" if len(named_steps) == 1 else f"runner-up to {s['best']['name']} at {s['best']['location']}"
        table.add_row(label, f"{r['name']} at {r['location']}: {r['z_behind']:.1f} noise SDs behind ({verdict})")
    for s in report["steps"]:
        if s["step"] == "swap" and s["kept"]:
            r, new = s["replaced"], s["tried"][0]["effect"]
            table.add_row("swapped", f"{r['name']} at {r['location']} (named while another effect was missing) "
                          f"-> {new['name']} at {new['location']}")
    table.add_row("gap before -> after", f"{np.rad2deg(report['gap_before']):.3f} -> {np.rad2deg(report['gap_after']):.3f} deg RMS")
    table.add_row("verdict", f"{report['verdict']}: {report['verdict_reason']}")
    table.add_row("run time", f"{report['timing_s']['total_with_io']:.1f} s")
    console.print(table)
    console.print(f"wrote {out / 'report.json'}, {out / 'report.png'}, {report['model_augmented'][0]}")


@app.command()
@clean_errors
def export(series: Path = typer.Argument(..., help="series.h5 of a run, sweep or experiment"),
           to: str = typer.Option("sto", "--to", help="sto (OpenSim states, controls, forces), mot (OpenSim motion) "
                                                  "or csv (one table)"),
           case: Optional[str] = typer.Option(None, "--case", help="case id or variant (files holding several)"),
           out: Optional[Path] = typer.Option(None, "--out", help="output folder (default: beside the series)")):
    """Export a stored result's time series as OpenSim .sto files or a CSV table.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo export results/healthy/series.h5 --to sto --out results/healthy_sto
    """
    from fingerexo_cli.workflows.export import export_series

    out = out or series.parent / f"export_{case or 'trial'}"
    for path in export_series(series, out, to=to, case=case):
        console.print(f"wrote {path}", markup=False, highlight=False)


@app.command("build-models")
@clean_errors
def build_models(out: Optional[Path] = typer.Option(None, "--out", help="folder for the MJCF files "
                                                      "(default models/, with --priors results/models_prior/)"),
                 priors: bool = typer.Option(False, "--priors", help="the design priors [ASSUMED], not the "
                                                                    "calibrated [CAL] values")):
    """Regenerate models/finger.xml, finger_exo.xml (strapped) and finger_exo_rocking.xml from the parameter
    tables and the [CAL] table (--priors: from the priors alone, e.g. a virtual rig for `fingerexo synth`).

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo build-models --priors --out results/models_prior
    """
    from fingerexo_cli.model.generate import write_models

    out = out or (RESULTS / "models_prior" if priors else REPO_ROOT / "models")
    if priors and out.resolve() == (REPO_ROOT / "models").resolve():
        raise SpecError("build-models --priors: --out must not be models/ (its files carry the [CAL] values)")
    for path in write_models(out, calibrated=not priors):
        console.print(f"wrote {path}")


@app.command()
@clean_errors
def render(model: Path = typer.Argument(DEFAULT_MODEL, help="MJCF model"),
           out: Path = typer.Option(REPO_ROOT / "models" / "finger_exo.png", "--out", help="PNG (still) or GIF"),
           series: Optional[Path] = typer.Option(None, "--series", help="series.h5 of a trial: animate it (GIF)"),
           width: int = typer.Option(640, "--width", help="image width, pixels"),
           height: int = typer.Option(480, "--height", help="image height, pixels"),
           camera: str = typer.Option("auto", "--camera", help="a camera of the model by name, or auto (frame "
                                                               "the moving parts)"),
           focus: Optional[str] = typer.Option(None, "--focus", help="auto camera: frame this body's subtree "
                                                                   "(e.g. secondmc: a MyoSuite hand's index finger)"),
           azimuth: float = typer.Option(120.0, "--azimuth", help="auto camera azimuth, deg"),
           elevation: float = typer.Option(-30.0, "--elevation", help="auto camera elevation, deg")):
    """Render the model offscreen (MUJOCO_GL=osmesa or egl): a still, or an animation of a trial.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM; 2 also where no OpenGL context can be made (the line names MUJOCO_GL).

    Example: fingerexo render models/finger_exo.xml --out finger.png  (with MUJOCO_GL=osmesa)
    """
    from fingerexo_cli.viz.render import View, render_animation, render_still

    view = View(camera=camera, focus=focus, azimuth_deg=azimuth, elevation_deg=elevation)
    if series is None:
        render_still(model, out, width, height, view)
    else:
        render_animation(model, series, out, width, height, view=view)
    console.print(f"wrote {out}")


@app.command("compare-opensim")
@clean_errors
def compare_opensim(config: Path = typer.Argument(..., help="trial YAML for our CMC (e.g. configs/arm26.yaml)"),
                    opensim_setup: Path = typer.Option(..., "--opensim-setup", help="OpenSim CMCTool setup XML"),
                    set_: list[str] = typer.Option([], "--set", help="override a field of CONFIG: KEY=VALUE"),
                    out: Optional[Path] = typer.Option(
                        None, "--out", help="output folder (default results/compare_opensim/<config name>)")):
    """Run OpenSim's CMC (the optional extra: pip install -e .\\[opensim]) and ours on the same motion; compare them.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo compare-opensim configs/arm26.yaml --opensim-setup ../shared/peers/opensim_arm26/arm26_Setup_ComputedMuscleControl.xml
    """
    from fingerexo_cli.workflows.compare_opensim import compare_opensim as run_comparison

    out = out or RESULTS / "compare_opensim" / config.stem
    result = run_comparison(config, opensim_setup, out, set_)
    table = Table(title=f"OpenSim CMC vs fingerexo ({config.name}) -> {out}")
    for column in ("quantity", "name", "OpenSim", "fingerexo", "RMS diff", "corr"):
        table.add_column(column, justify="left" if column in ("quantity", "name") else "right",
                         no_wrap=column != "quantity")
    for row in result.rows:
        cells = [row["opensim"], row["fingerexo"], row["rms_difference"], row["correlation"]]
        unit = "" if row["unit"] in ("-", "x") else f" ({row['unit']})"
        table.add_row(row["quantity"] + unit, row["name"], *["" if v != v else f"{v:.3g}" for v in cells])
    console.print(table)
    for note in result.notes:
        console.print(f"note: {note}", markup=False, highlight=False, soft_wrap=True)


class SchemaKind(str, Enum):
    study = "study"
    trial = "trial"


@app.command()
@clean_errors
def sweep(config: Path = typer.Argument(..., help="study YAML (trial, sweep, pathology, series, time_limit_s)"),
          workers: Optional[int] = typer.Option(None, "--workers", min=1, help="parallel cases (default: CPU count)"),
          out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/<config name>)"),
          resume: bool = typer.Option(False, "--resume", help="skip the cases already done in the output folder"),
          executor: Optional[ExecutorKind] = typer.Option(
              None, "--executor", help="process pool (default), dask, or serial (dask with --scheduler)"),
          scheduler: Optional[str] = typer.Option(None, "--scheduler", help="address of a running Dask scheduler"),
          series: Optional[SeriesMode] = typer.Option(None, "--series", help="override the study's series setting")):
    """Run every case of a study; write metrics.parquet, series.h5 and manifest.json.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C (what finished is kept; --resume continues); 143 SIGTERM.

    Example: fingerexo sweep configs/stiffness.yaml --workers 2 --resume
    """
    from fingerexo_cli.batch.study import run_study

    out = out or RESULTS / config.stem
    kind = executor.value if executor else ("dask" if scheduler else "process")
    if scheduler and kind != "dask":
        raise SpecError(f"--scheduler {scheduler}: needs --executor dask")
    try:
        summary = run_study(config, out, workers=workers, executor=kind, scheduler=scheduler, resume=resume,
                            series=series.value if series else None, progress=True,
                            log=lambda message: console.print(message, markup=False, highlight=False))
    except KeyboardInterrupt:    # before the cases started (validation, cluster start-up) or a second Ctrl-C
        raise _stopped("sweep", f"whatever finished is in {out}; continue with --resume")
    counts = ", ".join(f"{n} {status}" for status, n in summary.counts.items())
    if summary.interrupted:
        raise _stopped("sweep", f"{summary.n_run} cases finished in this run ({counts}); "
                                f"{summary.n_missing} of {summary.n_cases} not run; results flushed to {out}; "
                                "continue with --resume")
    skipped = f", {summary.n_skipped} skipped (already done)" if summary.n_skipped else ""
    console.print(f"{summary.n_cases} cases ({counts}){skipped} in {summary.wall_s:.1f} s -> {out}",
                  markup=False, highlight=False, soft_wrap=True)


@app.command()
@clean_errors
def reproduce(out: Path = typer.Option(RESULTS / "reproduce", "--out", help="output folder"),
              full: bool = typer.Option(False, "--full", help="the paper's whole 2592-case grid instead of the slice"),
              model: Optional[Path] = typer.Option(None, "--model",
                                                   help="run everything on this model (e.g. models/finger_exo_rocking.xml)"),
              workers: Optional[int] = typer.Option(None, "--workers", min=1, help="parallel cases (default: CPU count)"),
              study: Optional[Path] = typer.Option(None, "--study", help="another stiffness study YAML (k1-k4 sweep)"),
              ensemble: Optional[Path] = typer.Option(None, "--ensemble",
                                                      help="score every member of an ensemble table (fingerexo "
                                                           "ensemble's ensemble.csv) and each finding across them")):
    """Rerun the paper's case study (healthy trial, six experiments, stiffness slice or --full grid) and score
    it finding by finding: scorecard.csv and scorecard.json (holds / departs / calibrated; with --ensemble:
    holds_in of ensemble_size members, holds / departs / undetermined).

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo reproduce --ensemble models/ensemble_plausible.csv
    """
    from fingerexo_cli.workflows.reproduce import reproduce as run_reproduce, reproduce_ensemble

    if ensemble is not None:
        if model is not None:
            raise SpecError("--ensemble: the members are the models; leave out --model")
        try:
            result = reproduce_ensemble(out, ensemble, full=full, workers=workers, study=study,
                                        log=lambda message: err_console.print(message, markup=False, highlight=False))
        except KeyboardInterrupt:
            raise _stopped("reproduce", f"the members that finished are in {out}")
        table = Table(title=f"paper findings over {len(result.members)} calibrations ({result.wall_s:.0f} s)")
        for column in ("section", "finding", "paper", "ours (central)", "range", "holds in", "verdict"):
            table.add_column(column, overflow="fold")
        styles = {"holds": "green", "calibrated": "cyan", "departs": "red", "undetermined": "yellow"}
        for f in result.findings:
            table.add_row(f.section, f.finding, f.paper, f.ours_central, f"{f.ours_min:.3g} .. {f.ours_max:.3g}",
                          f"{f.holds_in}/{f.ensemble_size}", f"[{styles.get(f.verdict, 'white')}]{f.verdict}[/]")
        console.print(table)
        counts = ", ".join(f"{n} {verdict}" for verdict, n in result.counts.items())
        console.print(f"{len(result.findings)} findings: {counts}; {result.wall_s:.0f} s -> {out}", markup=False,
                      highlight=False)
        return
    try:
        result = run_reproduce(out, full=full, model=model, workers=workers, study=study,
                               log=lambda message: err_console.print(message, markup=False, highlight=False))
    except KeyboardInterrupt:
        raise _stopped("reproduce", f"the parts that finished are in {out}")
    table = Table(title=f"paper findings on {Path(result.model).name} ({result.study}, {result.wall_s:.0f} s)")
    for column in ("section", "finding", "paper", "ours", "verdict"):
        table.add_column(column, overflow="fold")
    styles = {"holds": "green", "calibrated": "cyan", "departs": "red", "not met": "red"}
    for f in result.findings:
        table.add_row(f.section, f.finding, f.paper, f.ours, f"[{styles.get(f.verdict, 'white')}]{f.verdict}[/]")
    console.print(table)
    counts = ", ".join(f"{n} {verdict}" for verdict, n in result.counts.items())
    console.print(f"{len(result.findings)} findings: {counts}; {result.wall_s:.0f} s -> {out}", markup=False,
                  highlight=False)


@app.command()
@clean_errors
def validate(file: Path = typer.Argument(..., help="trial, study, experiment, optimize, sensitivity or fit YAML")):
    """Check a YAML as its command would, without running it: 'ok: ...', or one line naming file and field.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field).

    Example: fingerexo validate configs/stiffness.yaml
    """
    from fingerexo_cli.workflows.validate import validate_file

    console.print(validate_file(file), markup=False, highlight=False)


@app.command()
@clean_errors
def schema(kind: SchemaKind = typer.Option(SchemaKind.study, "--kind", help="study or trial")):
    """Print the JSON Schema of a study or trial YAML.

    Exit codes: 0 done.

    Example: fingerexo schema --kind trial
    """
    from fingerexo_cli.config.study import study_json_schema, trial_json_schema

    body = study_json_schema() if kind == SchemaKind.study else trial_json_schema()
    typer.echo(json.dumps(body, indent=2))


@app.command("moment-arms")
@clean_errors
def moment_arms(model: Path = typer.Argument(..., help="MJCF model"),
                joint: Optional[str] = typer.Option(None, "--joint", help="sweep only this joint (default: all spanned)"),
                out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/moment_arms/MODEL)"),
                step: float = typer.Option(5.0, "--step", help="angle step, deg")):
    """Moment arm (mm, + = flexion) of every tendon actuator over each joint's range: CSV + PNG.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo moment-arms models/finger_exo.xml --joint pip --out results/moment_arms
    """
    from fingerexo_cli.workflows.fidelity.workflow import moment_arm_tables

    out = out or RESULTS / "moment_arms" / model.stem
    for path in moment_arm_tables(model, out, joint, step):
        console.print(f"wrote {path}", markup=False, highlight=False)


@app.command("fit-moment-arms")
@clean_errors
def fit_moment_arms(config: Path = typer.Argument(..., help="fit YAML (model, data CSVs, muscles/joints, eps)"),
                    out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/<config name>)")):
    """Fit moment-arm data (2nd-order polynomials) and optimise the muscle paths to them (Eq. 2).

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C; 143 SIGTERM.

    Example: fingerexo fit-moment-arms configs/moment_arms.yaml
    """
    from fingerexo_cli.workflows.fidelity.workflow import fit_moment_arms as run_fit

    out = out or RESULTS / config.stem
    outcome = run_fit(config, out)
    table = Table(title=f"{config.name}: Eq. (2) path optimisation")
    for column in ("muscle", "joint", "RMSE before (mm)", "RMSE after (mm)"):
        table.add_column(column, justify="right" if "RMSE" in column else "left")
    for row in outcome.summary:
        table.add_row(row["muscle"], row["joint"], f"{row['rmse_before_mm']:.3f}", f"{row['rmse_after_mm']:.3f}")
    console.print(table)
    for path in outcome.files.values():
        console.print(f"wrote {path}", markup=False, highlight=False)
    console.print(f"fit run time: {outcome.run_time_s:.1f} s (optimiser {outcome.optimiser_s:.1f} s, "
                  f"{outcome.n_evaluations} model evaluations)", markup=False, highlight=False)


@app.command()
@clean_errors
def optimize(config: Path = typer.Argument(..., help="optimisation YAML (trial, variables, objective, constraints)"),
             out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/<config name>)"),
             workers: Optional[int] = typer.Option(None, "--workers", min=1,
                                                   help="candidates evaluated in parallel (default: CPU count)"),
             resume: bool = typer.Option(False, "--resume", help="tell the evaluations in the folder to the sampler "
                                                                 "and continue to n_trials"),
             n_trials: Optional[int] = typer.Option(None, "--n-trials", min=1, help="override the YAML's n_trials"),
             executor: Optional[ExecutorKind] = typer.Option(None, "--executor", help="process pool (default) or serial")):
    """Optimise design variables (Optuna TPE, batches in parallel); write metrics.parquet, print the best design.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C (what finished is kept; --resume continues); 143 SIGTERM.

    Example: fingerexo optimize configs/optimize_stiffness.yaml --workers 2 --n-trials 40
    """
    from fingerexo_cli.workflows.optimise import best_table, run_optimization

    out = out or RESULTS / config.stem
    summary = run_optimization(config, out, workers=workers, executor=executor.value if executor else "process",
                               resume=resume, n_trials=n_trials, progress=True,
                               log=lambda message: console.print(message, markup=False, highlight=False))
    console.print(best_table(summary, config))
    if summary.interrupted:
        raise _stopped("optimize", f"{len(summary.rows)} of {summary.n_trials} evaluations in {out}; "
                                   "continue with --resume")
    console.print(f"{summary.n_run} evaluations in {summary.wall_s:.1f} s ({summary.n_previous} from before) -> {out}",
                  markup=False, highlight=False, soft_wrap=True)


@app.command()
@clean_errors
def calibrate(config: Path = typer.Argument(..., help="calibration YAML: an optimisation over design.* fields "
                                                      "with target metrics (configs/calibrate_paper.yaml)"),
              out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/<config name>)"),
              workers: Optional[int] = typer.Option(None, "--workers", min=1, help="parallel evaluations"),
              resume: bool = typer.Option(False, "--resume", help="continue the run in the output folder"),
              n_trials: Optional[int] = typer.Option(None, "--n-trials", min=1, help="override the YAML's n_trials"),
              apply: bool = typer.Option(False, "--apply", help="record the best feasible design as the model's "
                                                                "[CAL] values and regenerate models/")):
    """Fit the unpublished design values to target metrics with the design optimiser; --apply records them
    (fingerexo_cli/model/calibration_paper.json) and rebuilds the model files.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C (what finished is kept; --resume continues); 143 SIGTERM.

    Example: fingerexo calibrate configs/calibrate_plausible.yaml --workers 2
    """
    from fingerexo_cli.model.calibration import model_topology, record
    from fingerexo_cli.model.generate import write_models
    from fingerexo_cli.workflows.optimise import best_table, load_optimization, run_optimization
    from fingerexo_cli.config.base import resolve_paths

    out = out or RESULTS / config.stem
    plan = load_optimization(config, n_trials)
    topology = model_topology(resolve_paths(plan.base_trial, plan.path.parent)["model"])
    summary = run_optimization(config, out, workers=workers, resume=resume, n_trials=n_trials, progress=True,
                               log=lambda message: console.print(message, markup=False, highlight=False))
    console.print(best_table(summary, config))
    console.print(f"{len(summary.rows)} evaluations in {summary.wall_s:.1f} s -> {out} (topology {topology})",
                  markup=False, highlight=False)
    if summary.interrupted:
        _forget_unhandled_interrupt()
        raise typer.Exit(code=143 if _TERMINATED else 130)
    if apply:
        try:
            config_name = str(config.resolve().relative_to(REPO_ROOT))
        except ValueError:
            config_name = str(config)
        entry = record(out, topology, config_name)
        console.print(f"recorded [CAL] values of '{topology}' (objective {entry['objective']:.4g})", markup=False,
                      highlight=False)
        for path in write_models(REPO_ROOT / "models"):
            console.print(f"wrote {path}", markup=False, highlight=False)


@app.command()
@clean_errors
def ensemble(config: Path = typer.Argument(..., help="ensemble YAML: a calibration with priors, members, margin "
                                                     "(configs/ensemble_plausible.yaml)"),
             out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/<config name>)"),
             from_run: Optional[Path] = typer.Option(None, "--from", help="an earlier run of the calibration to "
                                                                          "draw from instead of running it"),
             workers: Optional[int] = typer.Option(None, "--workers", min=1, help="parallel evaluations"),
             apply: bool = typer.Option(False, "--apply", help="record the central member as the model's [CAL] "
                                                               "values and regenerate models/")):
    """Draw an ensemble of calibrations: the calibration's near-optimal fits, thinned for diversity, its most
    central member marked; write ensemble.csv (for reproduce --ensemble); --apply makes the central member
    the default model.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C (what finished is kept; --resume continues); 143 SIGTERM.

    Example: fingerexo ensemble configs/ensemble_plausible.yaml --from data/calibrate_plausible
    """
    from fingerexo_cli.model.calibration import record_member
    from fingerexo_cli.model.generate import write_models
    from fingerexo_cli.workflows.ensemble import generate_ensemble, load_ensemble

    out = out or RESULTS / config.stem
    plan = load_ensemble(config)
    if apply and plan.spec.set:
        raise SpecError(f"{config}: --apply: a what-if ensemble (field 'set') is not a calibration; its central "
                        "member is not recorded as the model's values")
    table = generate_ensemble(config, out, from_run=from_run, workers=workers, progress=from_run is None,
                              log=lambda message: console.print(message, markup=False, highlight=False))
    console.print(f"{len(table)} members (central: member {int(table.loc[table['central'], 'member'].iloc[0])}) "
                  f"-> {out / 'ensemble.csv'}", markup=False, highlight=False)
    if apply:
        from fingerexo_cli.workflows.optimise import load_optimization

        calibration = load_optimization(plan.calibration)
        entry = record_member(table, str(table["topology"].iloc[0]), _repo_relative(config),
                              _repo_relative(plan.calibration), calibration.spec.objective.model_dump(mode="json")["targets"])
        console.print(f"recorded the central member {entry['member']} as the [CAL] values of "
                      f"'{table['topology'].iloc[0]}'", markup=False, highlight=False)
        for path in write_models(REPO_ROOT / "models"):
            console.print(f"wrote {path}", markup=False, highlight=False)


def _repo_relative(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


@app.command()
@clean_errors
def sensitivity(config: Path = typer.Argument(..., help="sensitivity YAML (trial, parameters, metrics, trajectories)"),
                out: Optional[Path] = typer.Option(None, "--out", help="output folder (default results/<config name>)"),
                workers: Optional[int] = typer.Option(None, "--workers", min=1,
                                                      help="parallel evaluations (default: CPU count)"),
                executor: Optional[ExecutorKind] = typer.Option(None, "--executor",
                                                                help="process pool (default) or serial")):
    """Morris screening of metrics to assumed model values; write metrics.parquet, indices.csv, print the ranking.

    Exit codes: 0 done; 2 bad input (one line naming the file and the field); 130 Ctrl-C (what finished is kept; --resume continues); 143 SIGTERM.

    Example: fingerexo sensitivity configs/sensitivity.yaml --workers 2
    """
    from fingerexo_cli.workflows.sensitivity import ranking_table, run_sensitivity

    out = out or RESULTS / config.stem
    summary = run_sensitivity(config, out, workers=workers, executor=executor.value if executor else "process",
                              progress=True, log=lambda message: console.print(message, markup=False, highlight=False))
    console.print(ranking_table(summary))
    counts = ", ".join(f"{n} {status}" for status, n in summary.counts.items())
    console.print(f"{summary.n_points} points ({counts}), {summary.n_evaluations} evaluations in "
                  f"{summary.wall_s:.1f} s -> {out}", markup=False, highlight=False, soft_wrap=True)
    if summary.interrupted:
        _forget_unhandled_interrupt()
        raise typer.Exit(code=143 if _TERMINATED else 130)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
