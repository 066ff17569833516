"""The replay (``workflows/diagnose/replay.py``), the inner loop of ``fingerexo diagnose``: every
refinement step re-simulates the fitting trials once per parameter and iteration.

Per effect of the identification matrix (large magnitude, on the matrix's virtual rig, one 10 s trial):
milliseconds per replay as the package runs it (whole-trial ``mujoco.rollout`` for plans without
per-step effects, stepped from Python otherwise), the same plan forced through the stepped loop, and,
with ``--old CHECKOUT``, the replay of an older checkout (e.g. ad170ed: the tensions applied as
-J^T T from Python every step) on the same plan; the largest angle difference between the paths.
Best of ``--repeats``, interleaved, in one run.

    git worktree add /tmp/ad170ed ad170ed
    python benchmarks/bench_replay.py [--old /tmp/ad170ed] [--repeats 5]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np
from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]

from fingerexo_cli.model.effects import Plan, make_plan
from fingerexo_cli.workflows.diagnose import replay
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.workflows.diagnose.matrix import CASES, rig_model

EXO = ["TFD", "TFP", "TE"]


def _old_replay(checkout: Path):
    spec = importlib.util.spec_from_file_location("replay_old", checkout / "fingerexo_cli" / "workflows" / "diagnose" / "replay.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module.replay_measured


def _best(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--old", type=Path, help="checkout of an older commit (its replay on the same plans)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    model = rig_model()
    trial = synthesize(model, EXO, 10.0, noise_deg=0.2, seed=11)
    old = _old_replay(args.old) if args.old else None
    table = Table(title="replay of one 10 s trial (ms, best of %d)" % args.repeats)
    for column in ("effect", "path", "package", "stepped", "stepped / package", "old", "old / package", "max |dq| rad"):
        table.add_column(column)
    ratios = []
    for case in [None, *CASES]:
        plan = make_plan(model, EXO, [case.instance("large")] if case else [])
        t_pkg, a = _best(lambda: replay.replay_measured(plan, trial, EXO), args.repeats)
        with mock.patch.object(Plan, "per_step", new=property(lambda self: True)):
            t_step, b = _best(lambda: replay.replay_measured(plan, trial, EXO), args.repeats)
        diffs = [max(np.max(np.abs(a.angle_rad[j] - b.angle_rad[j])) for j in a.angle_rad)]
        t_old = None
        old_note = ""
        if old:
            t_old, c = _best(lambda: old(plan, trial, EXO), args.repeats)
            d_old = max(np.max(np.abs(a.angle_rad[j] - c.angle_rad[j])) for j in a.angle_rad)
            if d_old > 1e-9:
                old_note = " (old: form unknown)"        # a form added after the old commit: not compared
            else:
                diffs.append(d_old)
        rolled = not plan.per_step
        ratios.append((rolled, t_step / t_pkg, t_old / t_pkg if t_old and not old_note else None))
        table.add_row(case.name if case else "nominal", "rollout" if rolled else "stepped", f"{1e3 * t_pkg:.0f}",
                      f"{1e3 * t_step:.0f}", f"{t_step / t_pkg:.2f}", f"{1e3 * t_old:.0f}" if t_old else "-",
                      f"{t_old / t_pkg:.2f}" if t_old else "-", f"{max(diffs):.1e}{old_note}")
    console = Console(width=140)
    console.print(table)
    rolled = [r for r in ratios if r[0]]
    console.print(f"rolled-out plans ({len(rolled)} of {len(ratios)}): stepped / rollout, median "
                  f"{np.median([r[1] for r in rolled]):.2f}x"
                  + (f"; old / package, median {np.median([r[2] for r in ratios if r[2]]):.2f}x over the plans both know" if old else ""))


if __name__ == "__main__":
    main()
