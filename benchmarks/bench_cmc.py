"""CMC speed on the healthy trial: wall seconds per simulated second, control steps per second, and
where the time goes (MuJoCo stepping, the OSQP solve, the linearisation, the rest of the loop).

    python benchmarks/bench_cmc.py [--repeats 5]

Targets (issue: core engine): <= 0.05 s wall per simulated second on a 2-core machine; loop overhead
<= 2x the MuJoCo + QP time. Reference: OpenSim 4.6 CMC on arm26 takes ~46 s per simulated second here.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fingerexo_cli.cmc.loop import run_cmc
from fingerexo_cli.model.build import build_model
from fingerexo_cli.reference import reference_from_spec
from fingerexo_cli.spec.load import load_trial

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "healthy.yaml"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    spec = load_trial(CONFIG)
    built = build_model(spec)
    reference = reference_from_spec(spec.trajectory)
    rows = []
    for _ in range(args.repeats):
        traj = run_cmc(built, spec.cmc, reference, spec.trajectory.duration_s, spec.excitation_bounds)
        assert traj.status == "ok", traj.reason
        rows.append(np.r_[traj.wall_s, traj.extras["timing_s"]])
    best = np.array(rows)[np.argmin(np.array(rows)[:, 0])]
    wall, t_mj, t_qp, t_lin, t_rest = best
    sim_s = spec.trajectory.duration_s
    steps = sim_s / spec.cmc.interval_s
    print(f"healthy trial, {sim_s:g} s simulated, {steps:.0f} control steps of {1000 * spec.cmc.interval_s:g} ms, "
          f"best of {args.repeats}")
    print(f"{'quantity':44s} {'value':>10s}")
    print(f"{'wall s per simulated s':44s} {wall / sim_s:10.4f}   (target <= 0.05)")
    print(f"{'control steps per second':44s} {steps / wall:10.0f}")
    print(f"{'share in MuJoCo (mj_step1/2, mj_step)':44s} {t_mj / wall:10.1%}")
    print(f"{'share in the QP (OSQP update + solve)':44s} {t_qp / wall:10.1%}")
    print(f"{'share in the linearisation (MuJoCo calls + NumPy)':44s} {t_lin / wall:10.1%}")
    print(f"{'share in the rest of the loop':44s} {t_rest / wall:10.1%}")
    print(f"{'overhead / (MuJoCo + QP)':44s} {(t_lin + t_rest) / (t_mj + t_qp):10.2f}   (target <= 2)")
    print(f"{'speed-up over OpenSim CMC (46 s per sim s)':44s} {46.0 / (wall / sim_s):10.0f}x")


if __name__ == "__main__":
    main()
