"""Does every effect of the discrepancy library still do exactly what it did? For each effect (every
form) at its typical parameters and its first location on the virtual rig: two synthesized trials with
the effect hidden (what the rig "measures"), the screening of those trials on the nominal model (the
five best candidates: name, location, fitted parameters, residual), the effect's own screening force
tau_eff, and the replay of the first trial on the model with the effect installed. Written to one
``.npz``; two of them (an old revision's and a new one's) compared bit for bit.

    python benchmarks/same_effects.py OUT.npz             # on each revision
    python benchmarks/same_effects.py --compare BEFORE.npz AFTER.npz

``--with-diagnose``: also one whole ``fingerexo diagnose`` (the default model, tendon friction in the
capstan form at TFP and Coulomb friction at DIP hidden, two fitting trials and one held out, 6 s, 0.2 deg):
its report, less timings and file paths, compared as well (about a minute on 2 cores).

Used to show that a refactor of ``fingerexo_cli/model/effects/`` or of the diagnosis' stages changed no
number (the matrix's verdicts follow from these); exits 1 and names the differences otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

EXO = ["TFD", "TFP", "TE"]
DURATION_S = 2.0


def record() -> dict[str, np.ndarray]:
    from fingerexo_cli.model.effects import LIBRARY, EffectInstance, make_plan
    from fingerexo_cli.workflows.diagnose.matrix import rig_model
    from fingerexo_cli.workflows.diagnose.replay import replay_measured
    from fingerexo_cli.workflows.diagnose.screen import context_from_trials, screen
    from fingerexo_cli.workflows.diagnose.synth import synthesize

    model = rig_model()
    out: dict[str, np.ndarray] = {}
    for name, effect in LIBRARY.items():
        location = effect.locations(model, EXO)[0]
        inst = EffectInstance(name, location, effect.defaults())
        trials = [synthesize(model, EXO, duration_s=DURATION_S, seed=s, effects=[inst]) for s in (1, 2)]
        for i, trial in enumerate(trials):
            for joint, angle in sorted(trial.angle_rad.items()):
                out[f"{name}/trial{i}/{joint}"] = np.asarray(angle)
        ctx = context_from_trials(model, trials, EXO)
        for rank, result in enumerate(screen(ctx)[:5]):
            out[f"{name}/screen{rank}/label"] = np.array(f"{result.name}@{result.location}")
            out[f"{name}/screen{rank}/parameters"] = np.array([result.parameters[k] for k in sorted(result.parameters)])
            out[f"{name}/screen{rank}/sse"] = np.array(result.sse)
        out[f"{name}/tau"] = effect.tau(ctx, location, effect.defaults())
        replay = replay_measured(make_plan(model, EXO, [inst]), trials[0], EXO)
        for joint, angle in sorted(replay.angle_rad.items()):
            out[f"{name}/replay/{joint}"] = np.asarray(angle)
        print(f"{name} @ {location}: recorded", flush=True)
    return out


def _without_run_details(x):
    """A report less what differs between runs of the same numbers: timings and file paths."""
    if isinstance(x, dict):
        return {k: _without_run_details(v) for k, v in x.items()
                if k not in ("elapsed_s", "timing_s", "measured", "holdout", "model_augmented")}
    if isinstance(x, list):
        return [_without_run_details(v) for v in x]
    return x


def record_diagnose() -> dict[str, np.ndarray]:
    from fingerexo_cli.io.measured import write_measured
    from fingerexo_cli.model.build import load_model
    from fingerexo_cli.model.effects import EffectInstance
    from fingerexo_cli.workflows.diagnose.run import run_diagnose
    from fingerexo_cli.workflows.diagnose.synth import synthesize

    model_path = Path(__file__).resolve().parents[1] / "models" / "finger_exo.xml"
    model = load_model(model_path)
    hidden = [EffectInstance("tendon_friction_capstan", "TFP", {"mu_wrap": 0.6}),
              EffectInstance("coulomb_friction", "dip", {"f_Nm": 0.004})]
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for seed in (1, 2, 3):
            path = Path(tmp) / f"t{seed}.csv"
            write_measured(path, synthesize(model, EXO, duration_s=6.0, noise_deg=0.2, seed=seed, effects=hidden))
            paths.append(path)
        report = run_diagnose(model_path, paths[:2], paths[2:], Path(tmp) / "diagnosis", workers=2)
    print(f"diagnose: {report['verdict']}", flush=True)
    return {"diagnose/report": np.array(json.dumps(_without_run_details(report), sort_keys=True, default=float))}


def compare(before: str, after: str) -> list[str]:
    a, b = np.load(before), np.load(after)
    out = []
    if set(a.files) != set(b.files):
        out.append(f"keys differ: only before {sorted(set(a.files) - set(b.files))[:5]}, "
                   f"only after {sorted(set(b.files) - set(a.files))[:5]}")
    for key in sorted(set(a.files) & set(b.files)):
        x, y = a[key], b[key]
        numeric = x.dtype.kind in "fc" and y.dtype.kind in "fc"
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=numeric):
            out.append(f"{key}: differs" + (f" (max |diff| {np.nanmax(np.abs(x - y)):.3g})"
                                           if numeric and x.shape == y.shape else ""))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+")
    parser.add_argument("--compare", action="store_true")
    parser.add_argument("--with-diagnose", action="store_true", help="also one whole diagnosis")
    args = parser.parse_args()
    if args.compare:
        diffs = compare(*args.paths)
        n = len(np.load(args.paths[0]).files)
        print(f"{n} arrays compared: " + ("identical" if not diffs else f"{len(diffs)} differ"))
        for line in diffs[:20]:
            print("  " + line)
        return 1 if diffs else 0
    np.savez(args.paths[0], **record(), **(record_diagnose() if args.with_diagnose else {}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
