"""Study throughput: cases per minute at 1 and 2 workers on short cases, and the scaling efficiency.

    python benchmarks/bench_sweep.py [--cases 16] [--duration 2] [--executor process] [--workers 1 2]
    python benchmarks/bench_sweep.py --full          # configs/stiffness.yaml (2592 cases): total time
    python benchmarks/bench_sweep.py --contention    # one process alone vs two side by side

``--contention``: what two busy cores cost each process. The healthy trial's CMC (4 s simulated) and, as
the machine's own reference, a plain MuJoCo stepping loop of the same model (as many ``mj_step`` calls as
the CMC makes), each run by one process alone and by two at once, alternately, ``--rounds`` times; per
phase the best and the median per-process time. The CMC keeps within 15 % of its alone time side by side
(the target), or within 5 % of what the plain loop keeps (then the slowdown is the machine's).

The rate is the marginal one: (cases - 1) / (time of the last finished case - time of the first), so the
pool's start-up (interpreter, imports, warm-up) is left out; the total wall time is printed beside it.
Efficiency at N workers = rate(N) / (N x rate(1)).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import pandas as pd
import yaml

from fingerexo_cli.batch.study import run_study

REPO = Path(__file__).resolve().parents[1]


def short_study(folder: Path, cases: int, duration_s: float) -> Path:
    """``cases`` stiffness cases (k3 from 250 N/m in steps of 50) of the healthy trial, ``duration_s`` long."""
    body = {"trial": str(REPO / "configs" / "healthy.yaml"), "overrides": [f"trajectory.duration_s={duration_s}"],
            "sweep": {"parameters": {"k3": {"start": 250, "stop": 250 + 50 * (cases - 1), "step": 50}}},
            "series": "decimated"}
    path = folder / "bench_study.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def timed_run(study: Path, out: Path, workers: int, executor: str, phases: dict | None = None) -> tuple[float, float, int]:
    """(marginal cases per minute, total wall s, cases not ok); ``phases``: filled with the seconds to the
    first finished case (start-up), between the first and the last, and after the last (writing the files)."""
    finished: list[float] = []
    start = time.perf_counter()
    summary = run_study(study, out, workers=workers, executor=executor, progress=False,
                        on_case=lambda row: finished.append(time.perf_counter()))
    end = time.perf_counter()
    total = end - start
    span = finished[-1] - finished[0] if len(finished) > 1 else float("nan")
    rate = 60.0 * (len(finished) - 1) / span if span > 0 else float("nan")
    if phases is not None and finished:
        phases.update(start_s=finished[0] - start, cases_s=span, close_s=end - finished[-1])
    return rate, total, summary.n_cases - summary.counts["ok"]


def _contention_job(kind: str, repeats: int) -> list[float]:
    """Seconds per repeat of ``kind`` ('cmc': the healthy trial's CMC; 'mujoco': plain mj_step calls of its
    model, as many as the CMC makes), in this process."""
    import mujoco

    from fingerexo_cli.batch.plan import load_trial
    from fingerexo_cli.model.build import build_model
    from fingerexo_cli.sim.cmc.loop import run_cmc
    from fingerexo_cli.sim.reference import reference_from_spec

    built = build_model(load_trial(REPO / "configs" / "healthy.yaml", []))
    spec, reference = built.trial, reference_from_spec(built.trial.trajectory)
    n_steps = int(round(spec.trajectory.duration_s / built.model.opt.timestep))
    data = mujoco.MjData(built.model)
    run_cmc(built, spec.cmc, reference, spec.trajectory.duration_s, spec.excitation_bounds)     # warm
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        if kind == "cmc":
            run_cmc(built, spec.cmc, reference, spec.trajectory.duration_s, spec.excitation_bounds)
        else:
            mujoco.mj_resetData(built.model, data)
            mujoco.mj_step(built.model, data, nstep=n_steps)
        times.append(time.perf_counter() - start)
    return times


def contention(rounds: int, repeats: int) -> None:
    """Print the alone / side-by-side table of ``--contention``."""
    import multiprocessing as mp
    import statistics

    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        pool.starmap(_contention_job, [("mujoco", 1)] * 2)        # both workers imported and warm
        result = {(k, n): [] for k in ("cmc", "mujoco") for n in (1, 2)}
        for _ in range(rounds):
            for kind in ("cmc", "mujoco"):
                result[(kind, 1)] += pool.apply(_contention_job, (kind, repeats))
                for times in pool.starmap(_contention_job, [(kind, repeats)] * 2):
                    result[(kind, 2)] += times
    print(f"one process alone vs two side by side, {rounds} rounds x {repeats} repeats (s per repeat)")
    print(f"{'':28s} {'alone best':>11s} {'pair best':>10s} {'ratio':>6s} {'alone med':>10s} {'pair med':>9s} {'ratio':>6s}")
    ratios = {}
    for kind, label in (("cmc", "CMC, healthy trial (4 s)"), ("mujoco", "plain mj_step, same steps")):
        alone, pair = result[(kind, 1)], result[(kind, 2)]
        best = min(pair) / min(alone)
        med = statistics.median(pair) / statistics.median(alone)
        ratios[kind] = med
        print(f"{label:28s} {min(alone):11.4f} {min(pair):10.4f} {best:6.2f} {statistics.median(alone):10.4f} "
              f"{statistics.median(pair):9.4f} {med:6.2f}")
    print(f"CMC slowdown side by side (medians) {ratios['cmc'] - 1:+.0%} (target <= +15 %); the plain loop's "
          f"{ratios['mujoco'] - 1:+.0%}: the CMC is {ratios['cmc'] / ratios['mujoco'] - 1:+.0%} beyond it (target <= +5 %)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=16)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per case")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--executor", default="process", choices=["process", "dask", "serial"])
    parser.add_argument("--full", action="store_true", help="run configs/stiffness.yaml and print the total time")
    parser.add_argument("--out", type=Path, default=None, help="output folder for --full (default: a temp folder)")
    parser.add_argument("--contention", action="store_true", help="one process alone vs two side by side")
    parser.add_argument("--rounds", type=int, default=5, help="--contention: alternations of alone and pair")
    parser.add_argument("--repeats", type=int, default=5, help="--contention: runs per process per phase")
    args = parser.parse_args()
    if args.contention:
        contention(args.rounds, args.repeats)
        return

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.full:
            out = args.out or tmp / "stiffness"
            workers = args.workers[-1]
            phases: dict = {}
            rate, total, failed = timed_run(REPO / "configs" / "stiffness.yaml", out, workers, args.executor, phases)
            rows = pd.read_parquet(out / "metrics.parquet")
            cmc, case, sim = rows["wall_s"].sum(), rows["case_wall_s"].sum(), rows["sim_s"].sum()
            print(f"configs/stiffness.yaml: {len(rows)} cases, {args.executor} executor, {workers} workers: "
                  f"{total:.0f} s total ({total / 60:.1f} min; target <= 150 s), {rate:.0f} cases/min marginal, "
                  f"{failed} not ok")
            print(f"  start-up to the first case {phases['start_s']:.1f} s, the cases {phases['cases_s']:.1f} s, "
                  f"writing the files after the last {phases['close_s']:.1f} s")
            print(f"  in the workers: the CMC {cmc / case:.0%} of the case time (target >= 90 %), "
                  f"{cmc / sim:.4f} s of CMC per simulated second with both cores busy")
            return
        study = short_study(tmp, args.cases, args.duration)
        print(f"{args.cases} cases of the healthy trial, {args.duration:g} s simulated each, {args.executor} executor")
        print(f"{'workers':>8s} {'cases/min':>10s} {'total s':>8s} {'efficiency':>11s} {'not ok':>7s}")
        base = None
        for workers in args.workers:
            rate, total, failed = timed_run(study, tmp / f"w{workers}", workers, args.executor)
            base = base or rate / workers
            print(f"{workers:8d} {rate:10.1f} {total:8.2f} {rate / (workers * base):11.0%} {failed:7d}")


if __name__ == "__main__":
    main()
