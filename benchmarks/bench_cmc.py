"""CMC speed per model and QP solver, side by side in one run: wall seconds per simulated second, where
the time goes (MuJoCo stepping, the QP, the linearisation, the rest of the loop), the tracking error,
and each solver's accuracy on the same QPs.

    python benchmarks/bench_cmc.py [--config TRIAL.yaml ...] [--solver NAME ...] [--repeats 3]

Default configs: the finger's healthy trial and MyoSuite's full hand (configs/examples/myohand_index.yaml),
the hand with the exoskeleton module on its index (myohand_index_exo.yaml) and on each long finger
(myohand_four_exo.yaml), where ../shared/ is beside the checkout. Default solvers: ``daqp`` (DAQP called directly, warm-started:
the package default), ``osqp`` (OSQP every step) and every other solver qpsolvers finds installed
(Clarabel with ``pip install clarabel``). The runs of all (config, solver)
pairs are interleaved, so that they see the same machine load; the best of the repeats is reported.
On a shared machine compare the columns of one run, not runs of this script.

Accuracy: every QP of each config's trial is recorded and solved again by each solver; the table
gives the largest difference in any QP variable (activation, reserve torque) from OSQP run to 1e-12
with polishing (at 1e-10 OSQP itself is off by 1e-3 in one of the finger trial's QPs).

Targets (printed beside the measured ratios, all from the same run): the loop within 1.5x its own
MuJoCo stepping + QP time (its floor; printed too: the linearisation's own MuJoCo calls, timed alone,
and the loop against the floor with them, which no Python can remove while K is taken by finite
differences); the hand at <= 1.5x the finger's wall time per simulated second, the
hand with the exoskeleton module on its index finger at <= 2.5x, with a module on each long finger at <= 4x.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np

from fingerexo_cli.batch.plan import load_trial
from fingerexo_cli.model.build import build_model
from fingerexo_cli.sim.cmc import loop as loop_module
from fingerexo_cli.sim.cmc.dynamics import Linearizer
from fingerexo_cli.sim.cmc.loop import run_cmc
from fingerexo_cli.sim.cmc.qp import SOLVED, TrackingQP, installed_solvers, make_qp
from fingerexo_cli.sim.reference import reference_from_spec

ROOT = Path(__file__).resolve().parents[1]
FINGER = ROOT / "configs" / "healthy.yaml"
HAND = ROOT / "configs" / "examples" / "myohand_index.yaml"
HAND_EXO = ROOT / "configs" / "examples" / "myohand_index_exo.yaml"      # + the exoskeleton module on the index
HAND_FOUR = ROOT / "configs" / "examples" / "myohand_four_exo.yaml"      # + one module on each long finger
HAND_MODEL = ROOT.parent / "shared" / "external" / "myo_sim" / "hand" / "myohand.xml"


def _prepare(config: Path, solver: str):
    spec = load_trial(config, [f"cmc.solver={solver}"])
    built = build_model(spec)
    return built, built.trial, reference_from_spec(built.trial.trajectory)


def _run(prepared) -> dict:
    built, spec, reference = prepared
    traj = run_cmc(built, spec.cmc, reference, spec.trajectory.duration_s, spec.excitation_bounds)
    assert traj.status == "ok", traj.reason
    err = traj.qpos[:, traj.tracked_qpos] - traj.q_ref
    rms = np.rad2deg(np.sqrt(np.mean(err**2, axis=0)))
    return dict(wall=traj.wall_s, timing=traj.extras["timing_s"], rms=dict(zip(traj.tracked, rms)),
                sim_s=spec.trajectory.duration_s, steps=len(traj.time_s))


def _linearisation_mujoco_s(prepared) -> float:
    """Seconds per control step of the linearisation's MuJoCo calls alone (the actuator evaluations at
    x = 0, 1, the current x and a velocity probe; the moment and mass matrices; one position-stage
    evaluation per column of K, on the model the loop uses for it), timed in a tight loop at the trial's
    start: the part of the linearisation no Python can remove while K is taken by finite differences."""
    built, spec, reference = prepared
    m = built.model
    data = mujoco.MjData(m)
    loop_module.set_initial_state(built, data, reference)
    mujoco.mj_step1(m, data)
    problem = loop_module.make_problem(built, spec.cmc, reference, spec.excitation_bounds)
    lin = Linearizer(m, horizon_s=spec.cmc.interval_s, stiffness_dofs=problem.dofs, frequent_dofs=problem.dofs)
    reduced_columns, full_columns = lin._k_split
    reduced = (lin._reduced, lin._reduced_data) if len(reduced_columns) else None
    scratch = lin._scratch
    for d in (scratch, *(reduced[1:] if reduced else ())):
        d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = data.qpos, data.qvel, data.act, data.ctrl
    mass, moment = np.zeros((m.nv, m.nv)), np.zeros((m.nu, m.nv))
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(200):
            for _ in range(4):
                mujoco.mj_fwdActuation(m, data)
            mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                                    data.moment_colind)
            mujoco.mj_fullM(m, data, mass)
            for _ in range(len(reduced_columns) + (1 if len(reduced_columns) else 0)):
                lin._position_forces(reduced[1], reduced[0])
            for _ in full_columns:
                lin._position_forces(scratch, m)
        best = min(best, (time.perf_counter() - start) / 200)
    return best


def _recorded_qps(config: Path) -> tuple[list[tuple], dict]:
    """The QPs one trial solves (arguments of every solve), and the QP's shape."""
    built, spec, reference = _prepare(config, "daqp")
    calls, shape = [], {}
    real = loop_module.make_qp

    def recording(solver, n_x, n_t, fast=False, hard=None):
        qp = real(solver, n_x, n_t, fast=fast, hard=hard)
        shape.update(n_x=n_x, n_t=n_t, fast=fast, hard=hard)
        solve = qp.solve

        def record(*args):
            calls.append(tuple(np.array(a, copy=True) for a in args))
            return solve(*args)
        qp.solve = record
        return qp
    loop_module.make_qp = recording
    try:
        run_cmc(built, spec.cmc, reference, spec.trajectory.duration_s, spec.excitation_bounds)
    finally:
        loop_module.make_qp = real
    return calls, shape


def _accuracy(calls: list[tuple], shape: dict, solver: str) -> float:
    """Largest |x - x_ref| over the recorded QPs, x_ref from OSQP at 1e-12 (polished), solved in sequence
    as the loop does (warm starts and active sets carried from step to step)."""
    reference = TrackingQP(shape["n_x"], shape["n_t"], fast=shape["fast"], hard=shape["hard"])
    reference._solver.update_settings(eps_abs=1e-12, eps_rel=1e-12, max_iter=400000, polish_refine_iter=10)
    qp = make_qp(solver, shape["n_x"], shape["n_t"], fast=shape["fast"], hard=shape["hard"])
    worst = 0.0
    for args in calls:
        x_ref, x = reference.solve(*args), qp.solve(*args)
        if x_ref.status in SOLVED and x.ok:    # (a reference out of iterations is no reference)
            worst = max(worst, float(np.max(np.abs(x.x - x_ref.x))))
    return worst


TARGET_X_FINGER = {"myohand_index": 1.5, "myohand_index_exo": 2.5, "myohand_four_exo": 4.0}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", type=Path, action="append", help="trial YAML (repeatable)")
    parser.add_argument("--solver", action="append", help="cmc.solver (repeatable; default: every installed)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    configs = args.config or [FINGER] + ([HAND, HAND_EXO, HAND_FOUR] if HAND_MODEL.is_file() else [])
    solvers = args.solver or installed_solvers()
    pairs = [(c, s) for c in configs for s in solvers]
    prepared = {pair: _prepare(*pair) for pair in pairs}
    runs: dict[tuple, list[dict]] = {pair: [] for pair in pairs}
    for _ in range(args.repeats):
        for pair in pairs:
            runs[pair].append(_run(prepared[pair]))
    best = {pair: min(rows, key=lambda r: r["wall"]) for pair, rows in runs.items()}
    recorded = {c: _recorded_qps(c) for c in configs}
    accuracy = {c: {s: _accuracy(*recorded[c], s) for s in solvers} for c in configs}
    lin_mujoco = {pair: _linearisation_mujoco_s(prepared[pair]) for pair in pairs}

    print(f"CMC per model and QP solver, best of {args.repeats} (all runs interleaved)")
    labels = [f"{c.stem}/{s}" for c, s in pairs]
    width = max(22, max(len(label) for label in labels) + 2)
    print(f"{'quantity':44s}" + "".join(f"{label:>{width}s}" for label in labels))

    def row(label, fn, fmt):
        print(f"{label:44s}" + "".join(f"{fn(best[p], p):>{width}{fmt}}" for p in pairs))

    row("wall s per simulated s", lambda r, p: r["wall"] / r["sim_s"], ".4f")
    base = {s: best[(configs[0], s)]["wall"] / best[(configs[0], s)]["sim_s"] for s in solvers}
    row(f"x {configs[0].stem}, same solver (targets below)", lambda r, p: r["wall"] / r["sim_s"] / base[p[1]], ".2f")
    row(f"x {configs[0].stem}/{solvers[0]}", lambda r, p: r["wall"] / r["sim_s"] / base[solvers[0]], ".2f")
    for k, part in enumerate(("MuJoCo (mj_step1/2)", "QP", "linearisation", "rest of the loop")):
        row(f"  share in {part}", lambda r, p, k=k: r["timing"][k] / r["wall"], ".1%")
    row("  QP time per control step (ms)", lambda r, p: 1e3 * r["timing"][1] / r["steps"], ".3f")
    row("loop / its MuJoCo + QP floor (target <= 1.5)", lambda r, p: r["wall"] / (r["timing"][0] + r["timing"][1]), ".2f")
    row("  linearisation's MuJoCo calls alone (ms/step)", lambda r, p: 1e3 * lin_mujoco[p], ".3f")
    row("loop / (MuJoCo + QP + those calls)", lambda r, p: r["wall"] / (r["timing"][0] + r["timing"][1]
                                                                         + lin_mujoco[p] * r["steps"]), ".2f")
    row("worst joint RMS tracking error (deg)", lambda r, p: max(r["rms"].values()), ".3f")
    print(f"targets, x {configs[0].stem} (the finger with its exoskeleton): " + "; ".join(
        f"{c.stem} <= {TARGET_X_FINGER[c.stem]:g}" for c in configs if c.stem in TARGET_X_FINGER))
    print(f"\nQP accuracy: largest |x - OSQP at 1e-12| over each trial's QPs (x: activations, reserve torques)")
    print(f"{'solver':20s}" + "".join(f"{c.stem + f' ({len(recorded[c][0])} QPs)':>28s}" for c in configs))
    for s in solvers:
        print(f"{s:20s}" + "".join(f"{accuracy[c][s]:>28.2e}" for c in configs))


if __name__ == "__main__":
    main()
