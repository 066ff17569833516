"""Mutation testing of the core with mutmut: the kill rate per module, the surviving mutants listed.

Each module is mutated in a scratch copy of the checkout, against the tests written for it (its own
test files: fast, so every mutant is tried), with mutmut's settings of pyproject.toml except the module
and the tests. Mutations of strings (error messages) are left out: no physics depends on them.

    python benchmarks/mutation_score.py                   # every module below, ~1 h on 2 cores
    python benchmarks/mutation_score.py --only metrics    # one module
    # -> a table, results/mutation_score.json, results/mutation_survivors/<module>.txt (each survivor's diff)

Targets: kill rate >= 90 % for metrics, reactions and pathology, >= 75 % for the CMC loop.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".git", "results", "mutants", "__pycache__", "*.egg-info", ".pytest_cache",
                                ".benchmarks")
STRING_MUTATIONS = ["string.lower", "string.upper", "string.wrap", "string.method.swap"]

# module -> (file, the tests written for it, target kill rate)
TARGETS = {
    "metrics": ("fingerexo_cli/sim/metrics.py", ["tests/sim/test_metrics.py"], 0.90),
    "reactions": ("fingerexo_cli/sim/cmc/reactions.py", ["tests/sim/cmc/test_reactions.py"], 0.90),
    "pathology": ("fingerexo_cli/config/pathology.py", ["tests/config/test_pathology.py", "tests/test_registries.py"],
                  0.90),
    "loop": ("fingerexo_cli/sim/cmc/loop.py", ["tests/sim/cmc/test_loop.py"], 0.75),
    **{f"effects_{part}": (f"fingerexo_cli/model/effects/{part}.py",
                           ["tests/model/test_effect_physics.py", "tests/model/test_effects.py"], None)
       for part in ("plan", "joint", "cable")},
}


def mutmut_config(module_file: str, tests: list[str]) -> str:
    quoted = ", ".join(f'"{t}"' for t in tests)
    strings = ", ".join(f'"{s}"' for s in STRING_MUTATIONS)
    return (f'\n[tool.mutmut]\nsource_paths = ["fingerexo_cli/"]\nonly_mutate = ["{module_file}"]\n'
            f'also_copy = ["models/", "configs/", "data/"]\n'
            f'pytest_add_cli_args = ["-q", "-x", "-p", "no:cacheprovider"]\n'
            f'pytest_add_cli_args_test_selection = [{quoted}]\ndisable_mutation_types = [{strings}]\n')


def with_config(pyproject: str, config: str) -> str:
    head = pyproject.split("[tool.mutmut]")[0].rstrip()
    return head + "\n" + config


def score(name: str, children: int) -> dict:
    module_file, tests, target = TARGETS[name]
    scratch = Path(tempfile.mkdtemp(prefix=f"mutmut-{name}-"))
    repo = scratch / "repo"
    try:
        shutil.copytree(ROOT, repo, ignore=IGNORE, symlinks=True)
        (repo / "pyproject.toml").write_text(with_config((repo / "pyproject.toml").read_text(),
                                                         mutmut_config(module_file, tests)))
        start = time.perf_counter()
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        proc = subprocess.run([sys.executable, "-m", "mutmut", "run", "--max-children", str(children)], cwd=repo,
                              capture_output=True, text=True, env=env)
        wall = time.perf_counter() - start
        meta = repo / "mutants" / (module_file + ".meta")
        if not meta.is_file():
            return {"module": name, "file": module_file, "error": (proc.stdout + proc.stderr)[-2000:]}
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        killed = sorted(k for k, v in codes.items() if v not in (0, None))
        survived = sorted(k for k, v in codes.items() if v == 0)
        untested = sorted(k for k, v in codes.items() if v is None)
        diffs = []
        for key in survived:
            shown = subprocess.run([sys.executable, "-m", "mutmut", "show", key], cwd=repo, capture_output=True,
                                   text=True)
            diffs.append(f"# {key}\n{shown.stdout.strip()}\n")
        out = ROOT / "results" / "mutation_survivors"
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{name}.txt").write_text("\n".join(diffs))
        tried = len(killed) + len(survived)
        return {"module": name, "file": module_file, "tests": tests, "mutants": len(codes), "killed": len(killed),
                "survived": len(survived), "no_test": len(untested),
                "kill_rate": len(killed) / tried if tried else float("nan"), "target": target, "wall_s": wall,
                "survivors": survived}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", choices=sorted(TARGETS))
    parser.add_argument("--children", type=int, default=2)
    args = parser.parse_args()
    rows = [score(name, args.children) for name in (args.only or TARGETS)]
    table = Table(title="mutmut: kill rate per module (string mutations off)")
    for column in ("module", "mutants", "killed", "survived", "no test", "kill rate", "target", "s"):
        table.add_column(column)
    ok = True
    for r in rows:
        if "error" in r:
            table.add_row(r["module"], "error", "", "", "", "", "", "")
            Console(stderr=True).print(r["error"])
            ok = False
            continue
        meets = r["target"] is None or r["kill_rate"] >= r["target"]
        ok &= meets
        table.add_row(r["module"], str(r["mutants"]), str(r["killed"]), str(r["survived"]), str(r["no_test"]),
                      f"{100 * r['kill_rate']:.1f} %", "-" if r["target"] is None else f"{100 * r['target']:.0f} %",
                      f"{r['wall_s']:.0f}")
    Console().print(table)
    path = ROOT / "results" / "mutation_score.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(rows, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
