"""The QP step alone, on the QPs the finger's and the hand's trials solve: DAQP (the default), OSQP, and
optionally the hand-written certified active-set step this package used before DAQP (commit f8049fd),
loaded from a checkout of that commit, all on the same recorded QPs in one run.

    git worktree add /tmp/f8049fd f8049fd
    python benchmarks/bench_qp_step.py [--old /tmp/f8049fd] [--repeats 5]

Per solver and trial: microseconds per QP (best of the repeats; each pass solves the trial's QPs in
order, warm starts carried from QP to QP as in the loop) and the largest difference in any variable from
OSQP run to 1e-12 and polished (where that reference converged).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

from bench_cmc import FINGER, HAND, HAND_MODEL, _recorded_qps
from fingerexo_cli.sim.cmc.qp import SOLVED, TrackingQP, make_qp


def _old_active_set(checkout: Path):
    """The old module's TrackingQP (active set on), from ``checkout``'s fingerexo_cli/sim/cmc/qp.py."""
    spec = importlib.util.spec_from_file_location("qp_f8049fd", checkout / "fingerexo_cli" / "sim" / "cmc" / "qp.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module          # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return lambda n_x, n_t, fast, hard: module.TrackingQP(n_x, n_t, fast=fast, hard=hard, active_set=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--old", type=Path, help="checkout of commit f8049fd (the hand-written active-set step)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    factories = {"daqp": lambda n_x, n_t, fast, hard: make_qp("daqp", n_x, n_t, fast=fast, hard=hard),
                 "osqp": lambda n_x, n_t, fast, hard: make_qp("osqp", n_x, n_t, fast=fast, hard=hard)}
    if args.old is not None:
        factories["active set (f8049fd)"] = _old_active_set(args.old)
    configs = [FINGER] + ([HAND] if HAND_MODEL.is_file() else [])
    print(f"QP step per solver on each trial's recorded QPs (best of {args.repeats})")
    print(f"{'solver':24s}" + "".join(f"{c.stem + ' us/QP':>22s}{'max |dx|':>12s}" for c in configs))
    recorded = {c: _recorded_qps(c) for c in configs}
    reference = {}
    for c, (calls, shape) in recorded.items():
        ref = TrackingQP(shape["n_x"], shape["n_t"], fast=shape["fast"], hard=shape["hard"])
        ref._solver.update_settings(eps_abs=1e-12, eps_rel=1e-12, max_iter=400000, polish_refine_iter=10)
        reference[c] = [(r.x if r.status in SOLVED else None) for r in (ref.solve(*a) for a in calls)]
    for name, factory in factories.items():
        cells = []
        for c, (calls, shape) in recorded.items():
            best, worst = np.inf, 0.0
            for _ in range(args.repeats):
                qp = factory(shape["n_x"], shape["n_t"], shape["fast"], shape["hard"])
                start = time.perf_counter()
                results = [qp.solve(*a) for a in calls]
                best = min(best, (time.perf_counter() - start) / len(calls))
            for x_ref, r in zip(reference[c], results):
                if x_ref is not None and r.ok:
                    worst = max(worst, float(np.max(np.abs(r.x - x_ref))))
            cells.append(f"{1e6 * best:>22.1f}{worst:>12.1e}")
        print(f"{name:24s}" + "".join(cells))


if __name__ == "__main__":
    main()
