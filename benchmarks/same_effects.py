"""Does every effect of the discrepancy library still do exactly what it did? For each effect (every
form) at its typical parameters and its first location on the virtual rig: two synthesized trials with
the effect hidden (what the rig "measures"), the screening of those trials on the nominal model (the
five best candidates: name, location, fitted parameters, residual), the effect's own screening force
tau_eff, and the replay of the first trial on the model with the effect installed. Written to one
``.npz``; two of them (an old revision's and a new one's) compared bit for bit.

    python benchmarks/same_effects.py OUT.npz             # on each revision
    python benchmarks/same_effects.py --compare BEFORE.npz AFTER.npz

Used to show that a refactor of ``fingerexo_cli/model/effects/`` changed no number (the matrix's
verdicts follow from these: trials, screening, replays); exits 1 and names the differences otherwise.
"""

from __future__ import annotations

import argparse
import sys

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
    args = parser.parse_args()
    if args.compare:
        diffs = compare(*args.paths)
        n = len(np.load(args.paths[0]).files)
        print(f"{n} arrays compared: " + ("identical" if not diffs else f"{len(diffs)} differ"))
        for line in diffs[:20]:
            print("  " + line)
        return 1 if diffs else 0
    np.savez(args.paths[0], **record())
    return 0


if __name__ == "__main__":
    sys.exit(main())
