"""The whole identification matrix of ``fingerexo diagnose`` (the discrepancy workflow).

For every effect of the library at two magnitudes and two sensor-noise levels (0.2 and 1 deg), trials
are synthesized with the effect hidden (two fitting trials and one held-out trial of 10 s, different
multisine inputs), diagnosed, and scored: right effect and location named; fitted curve within 20 % RMS
of the true one (at 0.2 deg); held-out gap against the noise-free truth shrunk by >= 70 %. Then: no
hidden effect in 10 seeds (``none`` expected in >= 9), two effects hidden at once, and the run time
of ``diagnose`` on 3 trials of 10 s. Prints tables and writes ``results/bench_diagnose.json``.

Extended blocks (``--blocks a b c d``; ``--blocks base`` is the matrix above), each scored "right" as the
issue's matrix asks (the effect's family and location named, or ``partial`` where that is the truth):

* (a) forms: each effect that has a second functional form in the library, hidden in that form
  (tendon friction in the capstan form, Coulomb friction with a Stribeck peak, passive stiffness as a
  cubic spring, a strap with free play, a segment's centre of mass moved, a sensor's gain off, slack
  taken up gradually, a muscle's passive curve shifted; damping as a power law, n = 0.5, where the
  right answer also needs n != 1), 0.2 and 1 deg;
* (b) pairs: two effects at two different locations, every pair of the library's screened effects
  (``--pairs N``: the first N pairs), 0.2 deg;
* (c) coloured noise: every effect (large) under 0.4 deg of noise low-passed at 5 Hz plus 0.2 deg of
  slow drift, and 10 clean seeds under the same noise (false positives);
* (d) outside the library (``matrix.OUTSIDE_LIBRARY``): a 50 ms transport delay between the measured and
  the delivered tension, a PIP-DIP coupling spring, the hand rolled 30 deg (gravity tilted towards the
  hinges), a steady 1 N tone of FDPI; 0.2 and 1 deg (the right answer: ``partial`` or ``ambiguous``,
  never ``explained``);
* (e) inputs: Coulomb friction or viscous damping at DIP beside the large passive stiffness at PIP, 0.4
  deg, with the multisine and with the staircase inputs (``synth --input``; right: both named exactly);
* (f) clean data under noise of four colours, 0.4 deg each: white, low-passed at 5 Hz, AR(1) with
  rho = 0.95 (slow: its corner near 0.8 Hz), and that AR(1) plus 0.2 deg of drift; ``--clean-seeds``
  seeds each (right: the verdict ``none``; a ``partial`` with nothing named is a gap the noise model took
  for more than noise). ``--repeated``: the
  two fitting trials repeat one input, each with its own noise (``synth --noise-seed``), so the noise's
  size is read from their difference (``noise.source: repeats``), whatever its colour.

    python benchmarks/bench_diagnose.py [--quick] [--effects NAME ...] [--blocks base a b c d e] [--pairs N]
                                        [--first-pair K] [--clean-seeds N] [--cases LABEL ...] [--model MJCF]

``--model``: every block on another model than the virtual rig (e.g. ``models/finger_exo.xml``, the
calibrated default), with the rig's magnitudes; a case whose location the model lacks (the strap hinges
of interface compliance on the strapped topology) is left out and said so. ``--input``: the trials'
input design (``synth --input``): by default ``multisine`` on the rig (sized for it) and ``poses`` on
``--model`` (a path of postures where that finger holds still under constant tensions, planned on the
model: ``workflows/diagnose/poses.py``; the rig's multisines would drive the calibrated default into its
PIP stop), where block (e) compares nothing (one design). ``--settle-s S``: the trials start at rest
(``synth --settle-s``; default 0 on the rig, 1 s on ``--model``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import mujoco
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]

from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.run import exotendons_of
from fingerexo_cli.workflows.diagnose.synth import INPUTS
from fingerexo_cli.workflows.diagnose.matrix import (CASES, INPUT_DELAY_S, NOISE_LEVELS_DEG, OUTSIDE_LIBRARY, edited,
                                                      passes, rig_model, rig_text, run_matrix_case)
TWO_EFFECTS = (EffectInstance("joint_damping", "mcp", {"c_Nms": 3e-3, "exponent": 1.0}),
               EffectInstance("cable_slack", "TE", {"slack_N": 0.5}))


SECOND_FORMS = {"tendon_friction_capstan": "TFP", "coulomb_friction_stribeck": "dip",
                "nonlinear_passive_stiffness_cubic": "pip", "interface_compliance_deadband": "exo_mid",
                "segment_mass_com": "midph", "sensor_offset_gain": "mcp", "cable_slack_smooth": "TE",
                "passive_muscle_shift": "FDPI"}
POWER_LAW_DAMPING = EffectInstance("joint_damping", "mcp", {"c_Nms": 3e-3, "exponent": 0.5})   # its second form
COLOURED = dict(noise_deg=0.4, noise_cutoff_hz=5.0, drift_deg=0.2)
CLEAN_NOISES = {"white": dict(noise_deg=0.4), "low-pass 5 Hz": dict(noise_deg=0.4, noise_cutoff_hz=5.0),
                "AR(1) 0.95": dict(noise_deg=0.4, noise_ar1_rho=0.95),
                "AR(1) 0.95 + 0.2 deg drift": dict(noise_deg=0.4, noise_ar1_rho=0.95, drift_deg=0.2)}


def _right(r: dict, expect: str = "named") -> bool:
    return r["verdict"] in ("partial", "ambiguous") if expect == "partial" else bool(r["family_right"])


def extended_blocks(model, exo, blocks: list[str], n_pairs: int | None, bar, task,
                    effects: list[str] | None = None, first_pair: int = 0,
                    clean_seeds: int = 10, cases: list[str] | None = None,
                    checkpoint=lambda out: None, repeated: bool = False, source: str | Path | None = None,
                    trials: dict | None = None) -> dict[str, list[dict]]:
    """Blocks (a)-(f) of the module docstring on ``model`` (``source``: its MJCF text or file, for block
    (d)'s edits; the rig's by default): rows with 'block', 'case', 'right' (``effects``: only
    these effects in blocks (a) and (c), none with an empty list; ``clean_seeds``: block (c)'s clean seeds;
    ``cases``: only the cases of blocks (b), (d) and (e) with these labels). ``trials``: the trials' input
    design and settling (``run_matrix_case``'s ``input_design``, ``settle_s``). ``checkpoint(out)`` after
    every case."""
    trials = trials or {}
    by_name = {c.name: c for c in CASES}

    def present(*instances: EffectInstance) -> bool:       # the strapped topology has no strap hinges
        return all(i.location in i.effect.locations(model, exo) for i in instances)

    out: dict[str, list[dict]] = {}
    wanted = (lambda label: True) if not cases else (lambda label: label in cases)
    if "a" in blocks:
        out["a"] = []
        for name, location in SECOND_FORMS.items():
            if (effects and name not in effects) or not present(by_name[name].instance("large")):
                continue
            for noise in NOISE_LEVELS_DEG:
                r = run_matrix_case(model, exo, [by_name[name].instance("large")], noise, **trials)
                out["a"].append(r | {"case": f"{name}@{location}, {noise:g} deg", "right": _right(r)})
                checkpoint(out)
                bar.advance(task)
        if not effects or "joint_damping" in effects:
            for noise in NOISE_LEVELS_DEG:
                r = run_matrix_case(model, exo, [POWER_LAW_DAMPING], noise, **trials)
                right = _right(r) and any(e["name"] == "joint_damping" and abs(e["parameters"]["exponent"] - 1.0) > 0.1
                                          for e in r["named"])
                out["a"].append(r | {"case": f"joint_damping (power law, n = 0.5)@mcp, {noise:g} deg", "right": right})
                checkpoint(out)
                bar.advance(task)
    if "b" in blocks:
        screened = [c for c in CASES if c.name not in SECOND_FORMS]
        pairs = [(x, y) for i, x in enumerate(screened) for y in screened[i + 1:]
                 if x.location != y.location and present(x.instance("large"), y.instance("large"))]
        out["b"] = []
        for x, y in pairs[first_pair:None if n_pairs is None else first_pair + n_pairs]:
            label = f"{x.name}@{x.location} + {y.name}@{y.location}"
            if not wanted(label):
                continue
            r = run_matrix_case(model, exo, [x.instance("large"), y.instance("large")], 0.2, **trials)
            out["b"].append(r | {"case": label, "right": _right(r)})
            checkpoint(out)
            bar.advance(task)
    if "c" in blocks:
        out["c"] = []
        for case in (c for c in CASES if (effects is None or c.name in effects) and present(c.instance("large"))):
            r = run_matrix_case(model, exo, [case.instance("large")], **COLOURED, **trials)
            out["c"].append(r | {"case": f"{case.name}@{case.location}", "right": _right(r)})
            checkpoint(out)
            bar.advance(task)
        for seed in range(clean_seeds):
            r = run_matrix_case(model, exo, [], seeds=(400 + 3 * seed, 401 + 3 * seed), heldout_seed=402 + 3 * seed,
                                **COLOURED, **trials)
            out["c"].append(r | {"case": f"clean, seed {seed}", "right": not r["named"], "clean": True})
            checkpoint(out)
            bar.advance(task)
    if "e" in blocks:
        out["e"] = []
        stiffness = by_name["nonlinear_passive_stiffness"].instance("large")
        for friction in (EffectInstance("coulomb_friction", "dip", {"f_Nm": 1e-3}),
                         EffectInstance("joint_damping", "dip", {"c_Nms": 1e-3, "exponent": 1.0})):
            designs = ("multisine", "staircase") if trials.get("input_design", "multisine") != "poses" else ("poses",)
            for design in designs:
                label = f"{friction.name}@dip + stiffness@pip, 0.4 deg, {design}"
                if not wanted(label):
                    continue
                r = run_matrix_case(model, exo, [friction, stiffness], 0.4, **(trials | {"input_design": design}))
                out["e"].append(r | {"case": label, "right": bool(r["named_exactly"])})
                checkpoint(out)
                bar.advance(task)
    if "f" in blocks:
        out["f"] = []
        for kind, noise in CLEAN_NOISES.items():
            for seed in range(clean_seeds):
                inputs = (700 + 3 * seed,) * 2 if repeated else (700 + 3 * seed, 701 + 3 * seed)
                r = run_matrix_case(model, exo, [], seeds=inputs, heldout_seed=702 + 3 * seed,
                                    noise_seeds=(900 + 2 * seed, 901 + 2 * seed) if repeated else None, **noise,
                                    **trials)
                label = f"clean, {kind}, seed {seed}" + (", repeated input" if repeated else "")
                out["f"].append(r | {"case": label, "noise_kind": kind, "right": r["verdict"] == "none",
                                     "clean": True, "noise_source": r["noise"].get("source")})
                checkpoint(out)
                bar.advance(task)
    if "d" in blocks:
        out["d"] = []
        text = rig_text() if source is None else source
        for kind, edit in OUTSIDE_LIBRARY.items():
            truth = None if edit is None else edited(text, edit)
            for noise in NOISE_LEVELS_DEG:
                label = f"{kind}, {noise:g} deg"
                if not wanted(label):
                    continue
                r = run_matrix_case(model, exo, [], noise, input_delay_s=INPUT_DELAY_S if edit is None else 0.0,
                                    truth_model=truth, **trials)
                out["d"].append(r | {"case": label, "right": _right(r, "partial")})
                checkpoint(out)
                bar.advance(task)
    return out


def block_tables(console, blocks: dict[str, list[dict]]) -> None:
    titles = {"a": "(a) second functional forms", "b": "(b) two effects at two locations",
              "c": "(c) coloured noise (0.4 deg low-passed at 5 Hz + 0.2 deg drift)",
              "d": "(d) outside the library (right: partial)",
              "e": "(e) inputs: dry vs viscous friction beside a stronger stiffness, multisine vs staircase",
              "f": "(f) clean data, noise of four colours (right: verdict none)"}
    for key, rows in blocks.items():
        table = Table(title=titles[key])
        for column in ("case", "named", "forms chosen", "verdict", "right", "s"):
            table.add_column(column)
        for r in rows:
            forms = ", ".join(f"{f['chosen']}{'' if f['distinguishable'] else ' (~)'}" for f in r.get("forms", []))
            table.add_row(r["case"], ", ".join(f"{e['name']}@{e['location']}" for e in r["named"]) or "none",
                          forms or "-", r["verdict"], "yes" if r["right"] else "NO", f"{r['wall_s']:.0f}")
        console.print(table)
        effects = [r for r in rows if not r.get("clean")]
        clean = [r for r in rows if r.get("clean")]
        line = f"{titles[key]}: right {sum(r['right'] for r in effects)}/{len(effects)}"
        if clean:
            line += f"; clean data: false positives {sum(not r['right'] for r in clean)}/{len(clean)}"
            kinds = sorted({r["noise_kind"] for r in clean if "noise_kind" in r}, key=list(CLEAN_NOISES).index)
            line += "".join(f"; {k}: none in {sum(r['right'] for r in clean if r.get('noise_kind') == k)}"
                            f"/{sum(r.get('noise_kind') == k for r in clean)}" for k in kinds)
        line += f"; wall per case {max(r['wall_s'] for r in rows):.0f} s at most"
        console.print(line)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="large magnitude, 0.2 deg only; 3 none seeds")
    parser.add_argument("--effects", nargs="*", default=None)
    parser.add_argument("--noise", nargs="*", type=float, default=None, help="noise levels, deg (default 0.2 1)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench_diagnose.json")
    parser.add_argument("--blocks", nargs="*", default=["base"], help="base, a, b, c, d, e, f (module docstring)")
    parser.add_argument("--pairs", type=int, default=None, help="block (b): N pairs (all by default)")
    parser.add_argument("--first-pair", type=int, default=0, help="block (b): start at this pair (0-based)")
    parser.add_argument("--clean-seeds", type=int, default=10, help="block (c): clean seeds (after its effects; "
                        "--effects with no names: the clean seeds alone)")
    parser.add_argument("--cases", nargs="*", default=None, help="blocks (b), (d), (e): only the cases with these "
                        "labels (as the tables print them)")
    parser.add_argument("--model", type=Path, default=None, help="every block on this MJCF instead of the virtual rig")
    parser.add_argument("--input", choices=INPUTS, default=None, help="the trials' input design (synth --input; "
                        "default: multisine on the rig, poses on --model)")
    parser.add_argument("--repeated", action="store_true", help="block (f): the two fitting trials repeat one "
                        "input, each with its own noise")
    parser.add_argument("--settle-s", type=float, default=None, help="trials start at rest after this settling "
                        "(synth --settle-s; default: 0 on the rig, from the straight finger; 1 s on --model)")
    args = parser.parse_args()
    design = args.input or ("poses" if args.model else "multisine")
    settle_s = args.settle_s if args.settle_s is not None else (1.0 if args.model else 0.0)
    trials = {"input_design": design, "settle_s": settle_s}
    model = mujoco.MjModel.from_xml_path(str(args.model)) if args.model else rig_model()
    exo = exotendons_of(model)
    console = Console()
    console.print(f"model: {args.model or 'the virtual rig'}; inputs: {design}, settled {settle_s:g} s")
    missing = [c for c in CASES if c.location not in c.instance("large").effect.locations(model, exo)]
    if missing:
        console.print(f"left out (no such location in {args.model}): "
                      + ", ".join(f"{c.name}@{c.location}" for c in missing))
    if set(args.blocks) - {"base"}:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        path = args.out.with_name(args.out.stem + "_blocks.json")

        def checkpoint(out):        # every case as it ends: a long run interrupted keeps what it did
            path.write_text(json.dumps(out, indent=1, default=float))

        with Progress(console=console) as bar:
            task = bar.add_task("identification matrix, extended blocks", total=None)
            blocks = extended_blocks(model, exo, args.blocks, args.pairs, bar, task, args.effects,
                                     args.first_pair, args.clean_seeds, args.cases, checkpoint, args.repeated,
                                     args.model, trials)
        block_tables(console, blocks)
        checkpoint(blocks)
        console.print(f"wrote {path}")
        if "base" not in args.blocks:
            return
    cases = [c for c in CASES if (not args.effects or c.name in args.effects) and c not in missing]
    magnitudes = ("large",) if args.quick else ("small", "large")
    noises = args.noise or (NOISE_LEVELS_DEG[:1] if args.quick else NOISE_LEVELS_DEG)
    none_seeds = range(3) if args.quick else range(10)
    rows = []
    with Progress(console=console) as bar:
        task = bar.add_task("identification matrix", total=len(cases) * len(magnitudes) * len(noises) + len(none_seeds) + 2)
        for case in cases:
            for magnitude in magnitudes:
                for noise in noises:
                    r = run_matrix_case(model, exo, [case.instance(magnitude)], noise, **trials)
                    r |= {"effect": case.name, "location": case.location, "magnitude": magnitude, "noise_deg": noise,
                          "pass": passes(r, noise)}
                    rows.append(r)
                    bar.advance(task)
        nones = []
        for seed in none_seeds:
            r = run_matrix_case(model, exo, [], 1.0, seeds=(100 + 3 * seed, 101 + 3 * seed), heldout_seed=102 + 3 * seed,
                                **trials)
            nones.append(r)
            bar.advance(task)
        two = run_matrix_case(model, exo, list(TWO_EFFECTS), 0.2, **trials)
        bar.advance(task)
        timing = run_matrix_case(model, exo, [cases[0].instance("large")], 0.2, **trials)
        bar.advance(task)

    table = Table(title="identification matrix: right effect and location / curve error / gap shrink")
    for column in ("effect", "location", "magnitude", "noise deg", "named", "curve err", "gap shrink", "runner-up (z)", "pass", "s"):
        table.add_column(column)
    for r in rows:
        err = next(iter(r["curve_error"].values()))
        runner = r["runner_up"]
        table.add_row(r["effect"], r["location"], r["magnitude"], f"{r['noise_deg']:g}",
                      ", ".join(f"{e['name']}@{e['location']}" for e in r["named"]) or "none",
                      f"{err:.3f}", f"{r['gap_shrink']:.2f}",
                      f"{runner['name']}@{runner['location']} ({runner['z_behind']:.1f})" if runner else "-",
                      "yes" if r["pass"] else "NO", f"{r['wall_s']:.0f}")
    console.print(table)
    hit = Table(title="hit rate per effect, noise level and magnitude")
    hit.add_column("effect")
    combos = [(m, n) for m in magnitudes for n in noises]
    for m, n in combos:
        hit.add_column(f"{m}, {n:g} deg")
    for case in cases:
        cells = []
        for m, n in combos:
            sel = [r for r in rows if r["effect"] == case.name and r["magnitude"] == m and r["noise_deg"] == n]
            cells.append(f"{sum(r['pass'] for r in sel)}/{len(sel)}")
        hit.add_row(case.name, *cells)
    total = sum(r["pass"] for r in rows)
    hit.add_row("all", f"{total}/{len(rows)}", *[""] * (len(combos) - 1))
    console.print(hit)
    n_none = sum(not r["named"] for r in nones)
    console.print(f"no hidden effect (1 deg noise): 'none' in {n_none} of {len(nones)} seeds "
                  f"(named instead: {[r['named'] for r in nones if r['named']]})")
    console.print(f"two effects hidden ({', '.join(f'{e.name}@{e.location}' for e in TWO_EFFECTS)}): named "
                  f"{[(e['name'], e['location']) for e in two['named']]}; both right: {two['named_right']}; "
                  f"gap shrink {two['gap_shrink']:.2f}")
    console.print(f"diagnose on 3 trials of 10 s (2 fitting + 1 held-out): {timing['wall_s']:.1f} s wall")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"matrix": rows, "none": nones, "two_effects": two,
                                    "diagnose_wall_s": timing["wall_s"]}, indent=1, default=float))
    console.print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
