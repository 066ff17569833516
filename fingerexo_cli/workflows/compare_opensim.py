"""``fingerexo compare-opensim``: OpenSim's CMC and ours on the same motion, side by side.

OpenSim's CMC runs through the ``opensim`` Python package (optional: ``pip install "fingerexo[opensim]"``)
on a CMCTool setup file, in a temporary copy of the setup's folder (OpenSim resolves the setup's paths
relative to it and writes its results folder there), so the source folder is never written to. Ours
runs the trial YAML with its trajectory set to the setup's motion: ``desired_kinematics_file``,
``initial_time``/``final_time`` and ``lowpass_cutoff_frequency``; differences in the CMC settings
(time window, fast target, task gains) are reported as notes, not changed.

Timing: OpenSim's ``CMCTool.run()`` (its constructor loads the model and is not timed), against our
``run_trial`` less its model build (reference preparation, CMC loop, replay and metrics).

Compared, on the time window both tools report (OpenSim's CMC output starts after its 0.03 s of
initial-state integration and ends one time window before ``final_time``):

* tracking: RMS error per joint against each tool's own filtered reference (OpenSim: its
  ``*_pErr.sto``), the RMS difference between the two tools' angles and between the two references;
* forces: per muscle the mean tension of each, the RMS difference and the correlation;
* reserves: peak |reserve| per joint, and the reserve ratio of each (peak |reserve| / peak |net
  actuator torque| over the reserved joints; OpenSim's net torque from its muscle forces and the
  moment arms of its model at its states);
* wall time of each and their ratio.

Writes ``DIR/comparison.csv``, ``DIR/comparison.png`` (angles and muscle forces, both tools),
``DIR/opensim/`` (OpenSim's results folder and its log) and ``DIR/fingerexo/`` (our states, controls
and actuator forces as .sto, metrics.parquet).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import scipy.interpolate  # noqa: F401  (loaded before any timing, as OpenSim's libraries are)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from fingerexo_cli.batch.plan import read_trial_dict, trial_from_dict  # noqa: E402
from fingerexo_cli.errors import DataError, SolverError  # noqa: E402
from fingerexo_cli.io.opensim import Storage, read_storage, write_trial_sto  # noqa: E402
from fingerexo_cli.io.store import committed_folder, ensure_folder, final_path, save_figure, write_csv, write_table  # noqa: E402
from fingerexo_cli.sim.trial import run_trial  # noqa: E402


@dataclass(frozen=True)
class CMCSetup:
    """The parts of an OpenSim CMCTool setup file that the comparison uses (paths absolute)."""

    path: Path
    name: str
    model_file: Path
    results_dir: str
    motion_file: Path
    initial_time: float
    final_time: float
    cutoff_hz: float
    time_window_s: float
    fast_target: bool
    tasks: dict[str, dict]                      # coordinate -> {name, weight, kp, kv}
    reserves: dict[str, tuple[str, float]]      # actuator name -> (coordinate, optimal force)


@dataclass
class ComparisonResult:
    rows: list[dict]
    notes: list[str]
    out: Path
    files: list[Path] = field(default_factory=list)


def _text(root: ET.Element, tag: str, path: Path, default: str | None = None) -> str:
    node = root.find(f".//{tag}")
    if node is None or node.text is None or not node.text.strip():
        if default is not None:
            return default
        raise DataError(f"{path}: no <{tag}> in the CMCTool setup")
    return node.text.strip()


def _float(root: ET.Element, tag: str, path: Path, default: str | None = None) -> float:
    text = _text(root, tag, path, default)
    try:
        return float(text)
    except ValueError:
        raise DataError(f"{path}: <{tag}> is not a number: {text!r}") from None


def _parse_xml(path: Path) -> ET.Element:
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise DataError(f"{path}: not valid XML: {exc}") from None


def read_cmc_setup(path: Path | str) -> CMCSetup:
    """Parse a CMCTool setup file and the task and force-set files it names."""
    path = Path(path).resolve()
    root = _parse_xml(path)
    tool = root.find(".//CMCTool")
    if tool is None:
        raise DataError(f"{path}: no <CMCTool> element: not an OpenSim CMC setup file")
    folder = path.parent
    name = tool.get("name") or path.stem
    motion = _text(tool, "desired_kinematics_file", path)
    task_file = folder / _text(tool, "task_set_file", path)
    tasks: dict[str, dict] = {}
    for task in _parse_xml(task_file).iter("CMC_Joint"):
        on = (task.findtext("on") or "true").strip().lower() != "false"
        coordinate = (task.findtext("coordinate") or task.get("name") or "").strip()
        if on and coordinate:
            tasks[coordinate] = {key: float((task.findtext(key) or "nan").split()[0])
                                 for key in ("weight", "kp", "kv")}
            tasks[coordinate]["name"] = task.get("name") or coordinate
    reserves: dict[str, tuple[str, float]] = {}
    for force_file in _text(tool, "force_set_files", path, default="").split():
        for actuator in _parse_xml(folder / force_file).iter("CoordinateActuator"):
            reserves[actuator.get("name", "")] = ((actuator.findtext("coordinate") or "").strip(),
                                                  float((actuator.findtext("optimal_force") or "1").strip()))
    return CMCSetup(
        path=path, name=name, model_file=folder / _text(tool, "model_file", path),
        results_dir=_text(tool, "results_directory", path, default="Results"), motion_file=folder / motion,
        initial_time=_float(tool, "initial_time", path), final_time=_float(tool, "final_time", path),
        cutoff_hz=_float(tool, "lowpass_cutoff_frequency", path, default="-1"),
        time_window_s=_float(tool, "cmc_time_window", path, default="0.01"),
        fast_target=_text(tool, "use_fast_optimization_target", path, default="false").lower() == "true",
        tasks=tasks, reserves=reserves)


def import_opensim():
    """The ``opensim`` module, with its default log file sink removed: OpenSim otherwise appends to an
    ``opensim.log`` in whatever folder is current at its first message (a model's folder while it
    loads). Raises :class:`SolverError` with one line when it cannot be imported."""
    try:
        import opensim  # lazy: OpenSim is an optional, heavy dependency (pip install opensim)
    except Exception as exc:  # ImportError, or a broken native library
        raise SolverError(f"compare-opensim needs the 'opensim' Python package (pip install "
                          f"\"fingerexo[opensim]\"), which cannot be imported here: "
                          f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
    opensim.Logger.removeFileSink()
    return opensim


@contextlib.contextmanager
def _output_to(path: Path):
    """Send this process's stdout and stderr (file descriptors 1 and 2: OpenSim's C++ log) to ``path``."""
    ensure_folder(path.parent)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with open(path, "ab") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


def _writable_copy(src: Path, dst: Path) -> None:
    shutil.copytree(src, dst, copy_function=shutil.copyfile)
    for folder, dirs, files in os.walk(dst):
        os.chmod(folder, os.stat(folder).st_mode | stat.S_IWUSR | stat.S_IXUSR)
        for name in files:
            p = os.path.join(folder, name)
            os.chmod(p, os.stat(p).st_mode | stat.S_IWUSR)


@dataclass
class OpenSimRun:
    wall_s: float
    states: Storage
    forces: Storage
    position_errors: Storage | None
    moment_arms: np.ndarray            # (n_times of states, n_muscles, n_coordinates), m
    muscles: list[str]
    coordinates: list[str]
    results: Path


def run_opensim_cmc(setup: CMCSetup, out: Path) -> OpenSimRun:
    """OpenSim's CMC on ``setup`` in a temporary copy of its folder; results copied to ``out``."""
    osim = import_opensim()
    out = Path(out)
    log = out / "opensim_cmc.log"
    folder = setup.path.parent
    for what, file in (("model_file", setup.model_file), ("desired_kinematics_file", setup.motion_file)):
        if not file.resolve().is_relative_to(folder):
            raise DataError(f"{setup.path}: <{what}> {file} is outside the setup's folder, which is what "
                            f"compare-opensim copies to run OpenSim in")
    with tempfile.TemporaryDirectory(prefix="fingerexo-opensim-") as tmp:
        work = Path(tmp) / setup.path.parent.name
        _writable_copy(setup.path.parent, work)
        results = work / setup.results_dir
        if results.exists():
            shutil.rmtree(results)
        cwd = os.getcwd()
        try:
            os.chdir(work)
            with _output_to(log):
                tool = osim.CMCTool(str(work / setup.path.name))      # loads the model: not timed
                start = time.perf_counter()
                ok = tool.run()
                wall = time.perf_counter() - start
        except Exception as exc:
            raise SolverError(f"{setup.path}: OpenSim's CMC raised {type(exc).__name__}: "
                              f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''} (log: {final_path(log)})") from None
        finally:
            os.chdir(cwd)
        if not ok:
            raise SolverError(f"{setup.path}: OpenSim's CMC did not finish (log: {final_path(log)})")
        shutil.copytree(results, ensure_folder(out), dirs_exist_ok=True)
        states = read_storage(out / f"{setup.name}_states.sto")
        forces = read_storage(out / f"{setup.name}_Actuation_force.sto")
        perr_path = out / f"{setup.name}_pErr.sto"
        perr = read_storage(perr_path) if perr_path.is_file() else None
        model_copy = work / setup.model_file.relative_to(setup.path.parent)
        muscles, coordinates, arms = _moment_arms(osim, model_copy, states, log)
    return OpenSimRun(wall, states, forces, perr, arms, muscles, coordinates, out)


def _state_column(storage: Storage, coordinate: str, kind: str = "value") -> np.ndarray:
    for label in storage.labels:
        if label == coordinate and kind == "value" or label.endswith(f"/{coordinate}/{kind}"):
            values = storage.columns[label]
            return np.deg2rad(values) if storage.in_degrees else values
    raise DataError(f"{storage.path}: no state column for coordinate {coordinate!r} ({kind})")


def _moment_arms(osim, model_file: Path, states: Storage, log: Path):
    """Moment arms (m) of every muscle about every coordinate at OpenSim's states."""
    with _output_to(log):
        model = osim.Model(str(model_file))
        state = model.initSystem()
    coords = model.getCoordinateSet()
    coordinates = [coords.get(i).getName() for i in range(coords.getSize())]
    muscle_set = model.getMuscles()
    muscles = [muscle_set.get(i).getName() for i in range(muscle_set.getSize())]
    q = {c: _state_column(states, c) for c in coordinates}
    arms = np.zeros((len(states.time), len(muscles), len(coordinates)))
    for k in range(len(states.time)):
        for c in coordinates:
            coords.get(c).setValue(state, float(q[c][k]), False)
        model.realizePosition(state)
        for i in range(len(muscles)):
            for j, c in enumerate(coordinates):
                arms[k, i, j] = muscle_set.get(i).computeMomentArm(state, coords.get(c))
    return muscles, coordinates, arms


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _corr(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2 or np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def _our_spec(config: Path, overrides: list[str], setup: CMCSetup, notes: list[str]):

    data = read_trial_dict(config, overrides)
    trajectory = dict(data.get("trajectory") or {})
    wanted = {"file": str(setup.motion_file), "start_s": setup.initial_time, "end_s": setup.final_time,
              "filter_hz": setup.cutoff_hz}
    for key, value in wanted.items():
        same_file = key == "file" and key in trajectory and Path(trajectory[key]).resolve() == Path(value).resolve()
        if key in trajectory and trajectory[key] != value and not same_file:
            notes.append(f"trajectory.{key}: {trajectory[key]!r} replaced by the setup's {value!r}")
    trajectory.update(wanted)
    trajectory.pop("duration_s", None)
    data["trajectory"] = trajectory
    spec = trial_from_dict(data, str(config), config.parent)
    cmc = spec.cmc
    if abs(cmc.interval_s - setup.time_window_s) > 1e-12:
        notes.append(f"cmc.interval_s {cmc.interval_s:g} s differs from the setup's cmc_time_window "
                     f"{setup.time_window_s:g} s")
    if (cmc.target == "fast") != setup.fast_target:
        notes.append(f"cmc.target {cmc.target} differs from the setup's use_fast_optimization_target "
                     f"{str(setup.fast_target).lower()}")
    for coordinate, task in setup.tasks.items():
        if (task["kp"], task["kv"]) != (cmc.kp, cmc.kv):
            notes.append(f"{coordinate}: setup kp, kv = {task['kp']:g}, {task['kv']:g}; ours {cmc.kp:g}, {cmc.kv:g}")
    return spec


def compare_opensim(config: Path | str, setup_path: Path | str, out: Path | str,
                    overrides: list[str] | None = None) -> ComparisonResult:
    """OpenSim's CMC and ours on the same motion, side by side (``fingerexo compare-opensim``).

    Runs ``opensim.CMCTool(setup).run()`` in a temporary copy of the setup's folder and our CMC on the
    setup's motion, time range and cut-off. Writes ``out/comparison.csv`` (quantity, name, unit, opensim,
    fingerexo, rms_difference, correlation), ``out/comparison.png``, ``out/opensim/`` and ``out/fingerexo/``.

    Parameters
    ----------
    config : Path or str
        Trial YAML for our CMC (e.g. ``configs/arm26.yaml``).
    setup_path : Path or str
        OpenSim CMC setup XML.
    out : Path or str
        Output folder.
    overrides : list of str, optional
        ``KEY=VALUE`` edits of our trial.

    Returns
    -------
    ComparisonResult
        ``rows`` (one per quantity and name: tracking RMS in deg, mean forces in N, RMS difference and
        correlation), ``notes`` (what differs between the two setups) and the files written.

    Raises
    ------
    SpecError
        The optional ``opensim`` package is not installed (``pip install -e ".[opensim]"``), or bad YAML.
    DataError
        The setup or its motion file is missing or malformed.

    Examples
    --------
    >>> from fingerexo_cli import compare_opensim
    >>> result = compare_opensim("configs/arm26.yaml",
    ...                          "../shared/peers/opensim_arm26/arm26_Setup_ComputedMuscleControl.xml", "results/arm26")
    >>> {r["quantity"] for r in result.rows} >= {"tracking_rms", "force_mean"}
    True
    """

    config, out = Path(config), Path(out)
    notes: list[str] = []
    setup = read_cmc_setup(setup_path)
    import_opensim()                                   # fail before running anything
    spec = _our_spec(config, list(overrides or []), setup, notes)
    with committed_folder(out, "compare-opensim") as out:
        return _compare_into(out, config, setup, spec, notes)


def _compare_into(out: Path, config: Path, setup: CMCSetup, spec, notes: list[str]) -> ComparisonResult:
    start = time.perf_counter()
    ours = run_trial(spec, source=str(config))
    our_total = time.perf_counter() - start
    metrics, series, attrs = ours.metrics, ours.series, ours.attrs
    if metrics["status"] != "ok":
        notes.append(f"fingerexo: status {metrics['status']}: {metrics['reason']}")
    our_wall = our_total - float(metrics.get("build_s", 0.0))
    files = write_trial_sto(out / "fingerexo", series, attrs, spec.model, spec.cmc.reserve_torque_Nm)
    write_table(out / "fingerexo" / "metrics.parquet", [metrics])

    osr = run_opensim_cmc(setup, out / "opensim")

    joint_of = {joint: column for joint, column in (spec.trajectory.columns or {}).items()}
    tracked = list(attrs["q_rad"])
    coordinate = {j: joint_of.get(j, j) for j in tracked}
    t_ours = series["time_s"] + spec.trajectory.start_s
    t_os = osr.states.time
    lo, hi = max(t_ours[0], t_os[0]), min(t_ours[-1], t_os[-1])
    window = (t_ours >= lo - 1e-9) & (t_ours <= hi + 1e-9)
    grid = t_ours[window]
    rows: list[dict] = []

    def add(quantity, name, unit, opensim, fingerexo, difference=float("nan"), correlation=float("nan")):
        rows.append({"quantity": quantity, "name": name, "unit": unit, "opensim": float(opensim),
                     "fingerexo": float(fingerexo), "rms_difference": float(difference),
                     "correlation": float(correlation)})

    q_ours = np.rad2deg(series["q_rad"][window])
    q_ref = np.rad2deg(series["q_ref_rad"][window])
    perr = osr.position_errors
    for k, j in enumerate(tracked):
        c = coordinate[j]
        q_os = np.rad2deg(np.interp(grid, t_os, _state_column(osr.states, c)))
        task = setup.tasks.get(c, {}).get("name", c)
        if perr is not None and task in perr.columns:
            rows_in = (perr.time >= lo - 1e-9) & (perr.time <= hi + 1e-9)
            err_os = perr.columns[task][rows_in]
            err_os = _rms(err_os if perr.in_degrees else np.rad2deg(err_os))
            ref_os = np.rad2deg(np.interp(perr.time[rows_in], t_os, _state_column(osr.states, c))) + (
                perr.columns[task][rows_in] if perr.in_degrees else np.rad2deg(perr.columns[task][rows_in]))
            ref_ours = np.rad2deg(np.interp(perr.time[rows_in], grid, series["q_ref_rad"][window][:, k]))
            ref_diff = _rms(ref_os - ref_ours)
        else:
            err_os, ref_diff = float("nan"), float("nan")
            notes.append(f"no OpenSim position errors for {c}: its tracking error is not reported")
        add("tracking_rms", j, "deg", err_os, _rms(q_ours[:, k] - q_ref[:, k]), _rms(q_os - q_ours[:, k]),
            _corr(q_os, q_ours[:, k]))
        add("reference_diff", j, "deg", float("nan"), float("nan"), ref_diff)

    force_names = list(attrs["force_N"])
    f_ours = series["force_N"][window]
    os_forces = osr.forces
    for i, muscle in enumerate(force_names):
        if muscle not in os_forces.columns:
            notes.append(f"muscle {muscle} is not in OpenSim's actuator forces")
            continue
        f_os = np.interp(grid, os_forces.time, os_forces.columns[muscle])
        add("force_mean", muscle, "N", np.mean(f_os), np.mean(f_ours[:, i]), _rms(f_os - f_ours[:, i]),
            _corr(f_os, f_ours[:, i]))

    reserve_of = {c: name for name, (c, _) in setup.reserves.items()}
    os_reserve_peak, os_net_peak = 0.0, 0.0
    for j in attrs.get("reserve_torque_Nm", []):
        c = coordinate.get(j, j)
        name = reserve_of.get(c)
        if name is None or name not in os_forces.columns:
            notes.append(f"OpenSim has no reserve for {c}")
            continue
        k = list(attrs["reserve_torque_Nm"]).index(j)
        r_os = os_forces.columns[name]
        add("peak_reserve", j, "N m", np.abs(r_os).max(), np.abs(series["reserve_torque_Nm"][:, k]).max())
        os_reserve_peak = max(os_reserve_peak, float(np.abs(r_os).max()))
        if c in osr.coordinates:
            jc = osr.coordinates.index(c)
            net = r_os.copy()
            for i, muscle in enumerate(osr.muscles):
                arm = np.interp(os_forces.time, osr.states.time, osr.moment_arms[:, i, jc])
                net += os_forces.columns[muscle] * arm
            os_net_peak = max(os_net_peak, float(np.abs(net).max()))
    add("reserve_ratio", "all", "-",
        os_reserve_peak / os_net_peak if os_net_peak > 0 else float("nan"), metrics.get("reserve_ratio", float("nan")))
    add("wall_time", "cmc", "s", osr.wall_s, our_wall)
    add("speed_ratio", "cmc", "x", osr.wall_s / our_wall, 1.0)
    notes.append(f"compared over t = {lo:.3f}-{hi:.3f} s of {setup.motion_file.name}; our CMC loop alone: "
                 f"{float(metrics.get('wall_s', float('nan'))):.3f} s, model build "
                 f"{float(metrics.get('build_s', 0.0)):.2f} s")

    csv = write_csv(out / "comparison.csv", pd.DataFrame(rows), index=False)
    png = plot_comparison(out / "comparison.png", grid, tracked, coordinate, q_ours, q_ref, osr, force_names, f_ours)
    files += [csv, png]
    return ComparisonResult(rows=rows, notes=notes, out=final_path(out), files=[final_path(f) for f in files])


def plot_comparison(path: Path, grid, tracked, coordinate, q_ours, q_ref, osr: OpenSimRun, force_names, f_ours) -> Path:
    fig, (ax_q, ax_f) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, j in enumerate(tracked):
        color = colors[k % len(colors)]
        ax_q.plot(grid, q_ref[:, k], color="0.6", lw=3, alpha=0.6, label="reference" if k == 0 else None)
        ax_q.plot(osr.states.time, np.rad2deg(_state_column(osr.states, coordinate[j])), color=color, lw=1.5,
                  label=f"{j} OpenSim")
        ax_q.plot(grid, q_ours[:, k], color=color, ls="--", lw=1.5, label=f"{j} fingerexo")
    ax_q.set_ylabel("joint angle (deg)")
    ax_q.legend(fontsize=8, ncol=2)
    for i, muscle in enumerate(force_names):
        color = colors[i % len(colors)]
        if muscle in osr.forces.columns:
            ax_f.plot(osr.forces.time, osr.forces.columns[muscle], color=color, lw=1.5, label=f"{muscle} OpenSim")
        ax_f.plot(grid, f_ours[:, i], color=color, ls="--", lw=1.5, label=f"{muscle} fingerexo")
    ax_f.set_ylabel("muscle tension (N)")
    ax_f.set_xlabel("time (s)")
    ax_f.legend(fontsize=7, ncol=3)
    ax_q.set_title("CMC: OpenSim (solid) vs fingerexo (dashed)")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path
