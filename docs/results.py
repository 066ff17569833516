"""Rerun the measurements the docs quote and write each one's table into ``docs/results/``.

    python docs/results.py              # every job (about 15 min on 2 cores)
    python docs/results.py bench_cmc    # one or more jobs by name
    python docs/results.py --list

Each job runs commands from the repository root, as a user would, and writes ``docs/results/NAME.md``
(what the commands printed: a Markdown table, or the terminal output in a code block, then one line
saying which command measured it, at which commit, on which machine) and ``docs/results/NAME.json``
(the same text with its provenance: commit, date, CPU count, Python and package versions, wall time).
The docs pages include the ``.md`` files (``--8<-- "results/NAME.md"``); ``README.md``'s results block is
copied from ``scorecard_ensemble.md``. ``tests/test_docs.py`` checks that every included table exists
and names its commit. A job refuses to run on a working tree with uncommitted changes to tracked files
outside ``docs/results/`` and ``README.md`` (``--allow-dirty`` records ``dirty: true``, which the test
refuses), so a table always names the code that measured it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results"
SCRATCH = Path("results") / "docs"          # run folders the jobs write, under the checkout's results/
PACKAGES = ("mujoco", "numpy", "scipy", "daqp", "osqp", "numba", "pandas")
README_BEGIN = "<!-- results: scorecard_ensemble.md (written by docs/results.py; do not edit) -->"
README_END = "<!-- /results -->"
ENV = {"COLUMNS": "120", "NO_COLOR": "1", "TERM": "dumb", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}


@dataclass(frozen=True)
class Job:
    """Commands whose output is one table of the docs.

    ``setup`` runs first (output not shown); ``shown`` are the commands a reader sees, each printed after
    a ``$`` prompt in a code block (``render="console"``), or the last one's output taken as Markdown
    (``render="markdown"``). ``returncodes`` are the exit codes each shown command may end with. A job makes
    every run its table reads itself (no folder of an earlier run, or of another commit, is reused)."""

    description: str
    shown: list[str]
    setup: list[str] = field(default_factory=list)
    render: str = "console"
    returncodes: tuple[int, ...] = (0,)
    clear: list[str] = field(default_factory=list)
    figures: dict[str, str] = field(default_factory=dict)     # a run's file -> its copy in docs/results/


PY = "python"
HAND_METRICS = ("status reserve_ratio limit_torque_share 'rms_deg_mcp?_flexion' 'rms_deg_pm?_flexion' "
                "'rms_deg_md?_flexion' 'peak_spring_force_N_*' 'mean_force_N_*T[FE]*' wall_s")
JOBS: dict[str, Job] = {
    "healthy_run": Job(
        "the main job: the paper's chosen design on the healthy finger",
        [f"fingerexo run configs/healthy.yaml --out {SCRATCH}/healthy"], clear=[f"{SCRATCH}/healthy"]),
    "bench_cmc": Job(
        "CMC speed per model and QP solver (finger and full hand)",
        [f"{PY} benchmarks/bench_cmc.py --solver daqp --solver osqp --repeats 3"]),
    "bench_sweep": Job(
        "sweep throughput at 1 and 2 workers",
        [f"{PY} benchmarks/bench_sweep.py --cases 16"]),
    "bench_sweep_full": Job(
        "the whole 2592-case stiffness grid on 2 workers (a few minutes)",
        [f"{PY} benchmarks/bench_sweep.py --full"]),
    "bench_contention": Job(
        "what two busy cores cost each process: the CMC and a plain MuJoCo loop, alone and side by side",
        [f"{PY} benchmarks/bench_sweep.py --contention --rounds 8 --repeats 5"]),
    "scorecard_ensemble": Job(
        "every finding of the paper over the 8 members of the plausible calibration ensemble",
        [f"{PY} docs/scorecard_table.py {SCRATCH}/reproduce_ensemble"], render="markdown",
        setup=[f"fingerexo reproduce --ensemble models/ensemble_plausible.csv --out {SCRATCH}/reproduce_ensemble"]),
    "scorecard_ensemble_full": Job(
        "the same over the paper's whole 2592-case grid (8 x 2592 cases: about half an hour on 2 cores)",
        [f"{PY} docs/scorecard_table.py {SCRATCH}/reproduce_ensemble_full"], render="markdown",
        setup=[f"fingerexo reproduce --ensemble models/ensemble_plausible.csv --full "
               f"--out {SCRATCH}/reproduce_ensemble_full"]),
    "scorecard_ensemble_rocking": Job(
        "the same over the rocking topology's ensemble",
        [f"{PY} docs/scorecard_table.py {SCRATCH}/reproduce_ensemble_rocking"], render="markdown",
        setup=[f"fingerexo reproduce --ensemble models/ensemble_plausible_rocking.csv "
               f"--out {SCRATCH}/reproduce_ensemble_rocking"]),
    "scorecard_single": Job(
        "the scorecard of each shipped topology's default fit",
        [f"{PY} docs/scorecard_table.py {SCRATCH}/reproduce_strapped {SCRATCH}/reproduce_rocking"],
        render="markdown",
        setup=[f"fingerexo reproduce --out {SCRATCH}/reproduce_strapped",
               f"fingerexo reproduce --model models/finger_exo_rocking.xml --out {SCRATCH}/reproduce_rocking"]),
    "scorecard_hand": Job(
        "the paper's findings on MyoHand's index finger with the module, beside the finger's (both topologies)",
        [f"{PY} docs/scorecard_table.py {SCRATCH}/reproduce_strapped {SCRATCH}/reproduce_hand "
         f"{SCRATCH}/reproduce_rocking {SCRATCH}/reproduce_hand_rocking"], render="markdown",
        setup=[f"fingerexo reproduce --out {SCRATCH}/reproduce_strapped",
               f"fingerexo reproduce --model models/finger_exo_rocking.xml --out {SCRATCH}/reproduce_rocking",
               f"fingerexo reproduce --model models/hosts/myohand_index_exo.yaml --out {SCRATCH}/reproduce_hand",
               f"fingerexo reproduce --model models/hosts/myohand_index_exo_rocking.yaml "
               f"--out {SCRATCH}/reproduce_hand_rocking"]),
    "experiments": Job(
        "the six virtual experiments on the default patient (from the strapped reproduce run)",
        [f"{PY} docs/experiments_table.py {SCRATCH}/reproduce_strapped"], render="markdown",
        setup=[f"fingerexo reproduce --out {SCRATCH}/reproduce_strapped"]),
    "sensitivity": Job(
        "Morris screening of the assumed values on the default patient",
        [f"{PY} docs/sensitivity_table.py {SCRATCH}/sensitivity"], render="markdown",
        setup=[f"fingerexo sensitivity configs/sensitivity.yaml --workers 2 --out {SCRATCH}/sensitivity"]),
    "devices": Job(
        "device controllers on the default patient", [f"{PY} docs/device_table.py"], render="markdown"),
    "fidelity": Job(
        "moment-arm fit (Eq. 2) of the shipped configuration",
        [f"{PY} docs/fidelity_table.py {SCRATCH}/moment_arms"], render="markdown",
        setup=[f"fingerexo fit-moment-arms configs/moment_arms.yaml --out {SCRATCH}/moment_arms"]),
    "arm26": Job(
        "OpenSim's CMC and ours on OpenSim's arm26 tutorial",
        ["fingerexo compare-opensim configs/arm26.yaml --opensim-setup "
         f"../shared/peers/opensim_arm26/arm26_Setup_ComputedMuscleControl.xml --out {SCRATCH}/arm26"]),
    "examples": Job(
        "the shipped examples on MyoSuite's models", [f"{PY} docs/examples_table.py"], render="markdown"),
    "diagnose_default": Job(
        "the discrepancy workflow's base matrix on the default patient, its pose-path inputs (about 12 min on 2 cores)",
        [f"{PY} benchmarks/bench_diagnose.py --quick --model models/finger_exo.xml "
         f"--out {SCRATCH}/bench_diagnose_default.json"]),
    "diagnose_pairs": Job(
        "block (b) on the default patient: the first 20 pairs of the library's screened effects at two locations",
        [f"{PY} benchmarks/bench_diagnose.py --blocks b --pairs 20 --model models/finger_exo.xml "
         f"--out {SCRATCH}/bench_diagnose_pairs.json"]),
    "diagnose_pairs_rest": Job(
        "block (b) on the default patient: the other 21 pairs (from the 21st on)",
        [f"{PY} benchmarks/bench_diagnose.py --blocks b --first-pair 20 --model models/finger_exo.xml "
         f"--out {SCRATCH}/bench_diagnose_pairs_rest.json"]),
    "diagnose_clean": Job(
        "block (f): clean data on the default patient, noise of four colours, one trial per input (about 4 min)",
        [f"{PY} benchmarks/bench_diagnose.py --blocks f --model models/finger_exo.xml "
         f"--out {SCRATCH}/bench_diagnose_clean.json"]),
    "diagnose_clean_repeated": Job(
        "block (f) with the two fitting trials repeating one input (the noise's size from their difference)",
        [f"{PY} benchmarks/bench_diagnose.py --blocks f --repeated --model models/finger_exo.xml "
         f"--out {SCRATCH}/bench_diagnose_clean_repeated.json"]),
    "poses_map": Job(
        "where constant cable tensions hold each shipped finger, and what the pose-path inputs sweep",
        [f"{PY} docs/poses_table.py models/finger_exo.xml models/finger_exo_rocking.xml"], render="markdown"),
    "diagnose_forms": Job(
        "block (a) on the default patient: each effect's second functional form",
        [f"{PY} benchmarks/bench_diagnose.py --blocks a --model models/finger_exo.xml "
         f"--out {SCRATCH}/bench_diagnose_forms.json"]),
    "diagnose_coloured": Job(
        "block (c) on the default patient: every effect under low-passed noise with drift, and clean seeds",
        [f"{PY} benchmarks/bench_diagnose.py --blocks c --model models/finger_exo.xml "
         f"--out {SCRATCH}/bench_diagnose_coloured.json"]),
    "diagnose_outside": Job(
        "block (d) on the default patient: effects outside the library (right: never explained)",
        [f"{PY} benchmarks/bench_diagnose.py --blocks d --model models/finger_exo.xml "
         f"--out {SCRATCH}/bench_diagnose_outside.json"]),
    "optimise": Job(
        "design optimisation against the 2592-case grid on the default patient (about 9 min on 2 cores)",
        [f"fingerexo sweep configs/stiffness.yaml --workers 2 --series none --out {SCRATCH}/stiffness",
         f"{PY} benchmarks/bench_optimize.py --grid {SCRATCH}/stiffness/metrics.parquet --initial corners --n 150",
         f"{PY} benchmarks/bench_optimize.py --grid {SCRATCH}/stiffness/metrics.parquet --initial corners --n 518"],
        clear=[f"{SCRATCH}/stiffness"]),
    "calibration_front": Job(
        "the calibration's trade-off between target error and implausibility (from the kept run)",
        [f"{PY} docs/calibration_front.py data/calibrate_plausible docs/figures/calibration_front.png --members"]),
    "hand_index": Job(
        "the exoskeleton module on MyoHand's index finger: the healthy motion",
        [f"fingerexo run configs/examples/myohand_index_exo.yaml --out {SCRATCH}/hand_index > /dev/null",
         f"{PY} docs/metrics_view.py {SCRATCH}/hand_index {HAND_METRICS}"],
        clear=[f"{SCRATCH}/hand_index"]),
    "hand_four": Job(
        "a module on each long finger of MyoHand: all four fingers track the healthy motion",
        [f"fingerexo run configs/examples/myohand_four_exo.yaml --out {SCRATCH}/hand_four > /dev/null",
         f"{PY} docs/metrics_view.py {SCRATCH}/hand_four {HAND_METRICS} 'rms_deg_mcp*_abduction'",
         f"fingerexo render models/hosts/myohand_four_exo.yaml --focus lunate --azimuth -8 --elevation -15 "
         f"--out {SCRATCH}/hand_four/device.png"],
        clear=[f"{SCRATCH}/hand_four"], figures={f"{SCRATCH}/hand_four/device.png": "hand_four_device.png"}),
    "hand_four_sweep": Job(
        "a stiffness study on one finger of the four-finger device",
        [f"fingerexo sweep configs/examples/studies/myohand_four_exo_middle_k3k4.yaml --workers 2 "
         f"--out {SCRATCH}/hand_four_sweep",
         f"{PY} docs/metrics_view.py {SCRATCH}/hand_four_sweep 'springs.*' status 'peak_spring_force_N_middle_k[34]' "
         "peak_spring_force_N_k3 rms_deg_mcp3_flexion mean_force_N_middle_TFD"],
        clear=[f"{SCRATCH}/hand_four_sweep"]),
    "own_model_first_try": Job(
        "your own model, step 1: a trial written for the finger's defaults",
        ["fingerexo validate configs/tutorial/elbow_first_try.yaml"], returncodes=(2,)),
    "own_model_validate": Job(
        "your own model, step 2: the trial that fits the elbow",
        ["fingerexo validate configs/tutorial/elbow.yaml", "fingerexo validate configs/tutorial/elbow_sweep.yaml"]),
    "own_model_run": Job(
        "your own model, step 3: a tracking run",
        [f"fingerexo run configs/tutorial/elbow.yaml --out {SCRATCH}/elbow"], clear=[f"{SCRATCH}/elbow"]),
    "own_model_sweep": Job(
        "your own model, step 4: a sweep, its table and its plots",
        [f"fingerexo sweep configs/tutorial/elbow_sweep.yaml --workers 2 --out {SCRATCH}/elbow_sweep",
         f"{PY} -c \"import pandas as pd; m = pd.read_parquet('{SCRATCH}/elbow_sweep/metrics.parquet'); "
         f"print(m[['muscles.BIClong.f0_scale', 'muscles.BRA.f0_scale', 'status', 'rms_deg_r_elbow_flex', "
         f"'mean_force_N_BICshort', 'reserve_ratio']].to_string(index=False))\"",
         f"fingerexo plot {SCRATCH}/elbow_sweep --metric mean_force_N_BICshort --out {SCRATCH}/elbow_sweep/plots"],
        clear=[f"{SCRATCH}/elbow_sweep"],
        figures={f"{SCRATCH}/elbow_sweep/plots/heatmap_mean_force_N_BICshort_muscles.BIClong.f0_scale_"
                 "muscles.BRA.f0_scale.png": "own_model_sweep_bicshort.png"}),
    "own_model_export": Job(
        "your own model, step 5: the run as OpenSim files",
        [f"fingerexo export {SCRATCH}/elbow/series.h5 --to sto --out {SCRATCH}/elbow_opensim",
         f"head -n 12 {SCRATCH}/elbow_opensim/states.sto"],
        setup=[f"fingerexo run configs/tutorial/elbow.yaml --out {SCRATCH}/elbow"],
        clear=[f"{SCRATCH}/elbow_opensim"]),
}


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def dirty_files() -> list[str]:
    """Tracked files changed and not committed, outside what this script writes."""
    # each line "XY PATH"; git() strips the output, so the first line may have lost X's blank
    changed = [line.split(maxsplit=1)[1] for line in git("status", "--porcelain", "--untracked-files=no").splitlines()]
    return [p for p in changed if not p.startswith("docs/results/") and p != "README.md"]


def provenance(commit: str, dirty: bool, wall_s: float) -> dict:
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"commit": commit, "dirty": dirty, "date": dt.date.today().isoformat(),
            "cpu_count": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
            "packages": versions, "wall_s": round(wall_s, 1)}


def shell(command: str) -> subprocess.CompletedProcess:
    env = {**os.environ, **ENV}
    bindir = str(Path(sys.executable).parent)
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    return subprocess.run(command, shell=True, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True)


def run_job(name: str, job: Job, commit: str, dirty: bool) -> dict:
    """Run one job; raise RuntimeError (with the command's output) where a command ends unexpectedly."""
    for folder in job.clear:
        shutil.rmtree(ROOT / folder, ignore_errors=True)
    start = time.perf_counter()
    for command in job.setup:
        done = shell(command)
        if done.returncode != 0:
            raise RuntimeError(f"{name}: setup `{command}` exited {done.returncode}:\n{done.stdout}")
    pieces = []
    for command in job.shown:
        done = shell(command)
        if done.returncode not in job.returncodes:
            raise RuntimeError(f"{name}: `{command}` exited {done.returncode}:\n{done.stdout}")
        text = done.stdout.rstrip()
        pieces.append((command, text, done.returncode))
    wall_s = time.perf_counter() - start
    for source, copy in job.figures.items():
        OUT.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / source, OUT / copy)
    if job.render == "markdown":
        body = pieces[-1][1]
    else:
        lines = []
        for command, text, code in pieces:
            lines.append(f"$ {command}")
            lines += [text] if text else []
            if code:
                lines.append(f"(exit code {code})")
        body = "```console\n" + "\n".join(lines) + "\n```"
    record = {"name": name, "description": job.description, "commands": job.setup + job.shown,
              **provenance(commit, dirty, wall_s), "body": body}
    return record


def footer(record: dict) -> str:
    versions = ", ".join(f"{k} {v}" for k, v in record["packages"].items() if v)
    commit = record["commit"][:7] + (" (uncommitted changes)" if record["dirty"] else "")
    return (f"<small>Generated by `python docs/results.py {record['name']}` at commit {commit}, "
            f"{record['date']}, {record['cpu_count']} CPUs ({record['machine']}, Python {record['python']}; "
            f"{versions}); {record['wall_s']:.0f} s.</small>")


def write(record: dict) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    name = record["name"]
    for suffix, text in ((".md", record["body"] + "\n\n" + footer(record) + "\n"),
                         (".json", json.dumps(record, indent=2) + "\n")):
        tmp = OUT / f".{name}{suffix}.tmp"
        tmp.write_text(text)
        tmp.replace(OUT / f"{name}{suffix}")


def update_readme() -> None:
    """Copy the ensemble scorecard into README.md between its markers."""
    source = OUT / "scorecard_ensemble.md"
    readme = ROOT / "README.md"
    text = readme.read_text()
    if not source.exists() or README_BEGIN not in text:
        return
    head, rest = text.split(README_BEGIN, 1)
    _, tail = rest.split(README_END, 1)
    readme.write_text(head + README_BEGIN + "\n" + source.read_text() + README_END + tail)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("jobs", nargs="*", help="job names (default: all)")
    parser.add_argument("--list", action="store_true", help="list the jobs and exit")
    parser.add_argument("--allow-dirty", action="store_true", help="run on uncommitted changes (recorded)")
    args = parser.parse_args(argv)
    if args.list:
        for name, job in JOBS.items():
            print(f"{name:22s} {job.description}")
        return 0
    unknown = [n for n in args.jobs if n not in JOBS]
    if unknown:
        print(f"error: unknown job(s) {', '.join(unknown)}; allowed: {', '.join(JOBS)}", file=sys.stderr)
        return 2
    dirty = dirty_files()
    if dirty and not args.allow_dirty:
        print(f"error: uncommitted changes to {', '.join(dirty[:5])}: commit first (or --allow-dirty)",
              file=sys.stderr)
        return 2
    commit = git("rev-parse", "HEAD")
    for name in args.jobs or list(JOBS):
        print(f"{name}: {shlex.join(JOBS[name].shown[:1])} ...", flush=True)
        record = run_job(name, JOBS[name], commit, bool(dirty))
        write(record)
        print(f"{name}: {record['wall_s']:.0f} s -> docs/results/{name}.md", flush=True)
    update_readme()
    return 0


if __name__ == "__main__":
    sys.exit(main())
