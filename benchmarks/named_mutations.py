"""Named mutations of the core, each of which some test must catch.

Each mutation is a small wrong change a plausible bug would make (a sign, a missing square root, a
feedback error taken one interval ahead...). For each, a scratch copy of the checkout gets the change,
and the tests that import the mutated module run in it; the mutation is *killed* when they fail.

    python benchmarks/named_mutations.py            # all, prints a table; exit 1 if one survives
    python benchmarks/named_mutations.py --only loop_kp_kv_swapped

The broad, automatic counterpart is ``mutmut run`` (configured in pyproject.toml; README, "Tests").
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".git", "results", "mutants", "__pycache__", "*.egg-info", ".pytest_cache",
                                ".benchmarks")


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str
    old: str
    new: str
    what: str
    tests: tuple[str, ...] = ()         # extra test files beyond those that import the module


MUTATIONS = (
    Mutation("reaction_torque_for_force", "fingerexo_cli/sim/cmc/reactions.py",
             "reaction[k] = data.cfrc_int[body_ids, 3:6]", "reaction[k] = data.cfrc_int[body_ids, 0:3]",
             "joint reaction: the subtree's moment read as its force"),
    Mutation("reaction_without_post_constraint", "fingerexo_cli/sim/cmc/reactions.py",
             "        mujoco.mj_rnePostConstraint(m, data)\n", "",
             "joint reaction: cfrc_int left stale (mj_rnePostConstraint skipped)"),
    Mutation("spring_tension_sign", "fingerexo_cli/sim/cmc/reactions.py",
             "tension = m.tendon_stiffness * (np.minimum(length - low, 0.0) + np.maximum(length - high, 0.0))",
             "tension = -m.tendon_stiffness * (np.minimum(length - low, 0.0) + np.maximum(length - high, 0.0))",
             "spring tension with the wrong sign"),
    Mutation("loop_kp_kv_swapped", "fingerexo_cli/sim/cmc/loop.py",
             "qdd_des = ref_qdd[k] + cmc.kv * (ref_qd[k] - data.qvel[dofs]) + cmc.kp * (ref_q[k] - data.qpos[qadr])",
             "qdd_des = ref_qdd[k] + cmc.kp * (ref_qd[k] - data.qvel[dofs]) + cmc.kv * (ref_q[k] - data.qpos[qadr])",
             "CMC feedback: kp and kv swapped"),
    Mutation("loop_errors_one_interval_ahead", "fingerexo_cli/sim/cmc/loop.py",
             "qdd_des = ref_qdd[k] + cmc.kv * (ref_qd[k] - data.qvel[dofs]) + cmc.kp * (ref_q[k] - data.qpos[qadr])",
             "qdd_des = ref_qdd[k] + cmc.kv * (ref_qd[min(k + 1, n_steps - 1)] - data.qvel[dofs]) "
             "+ cmc.kp * (ref_q[min(k + 1, n_steps - 1)] - data.qpos[qadr])",
             "CMC feedback: errors against the reference one interval ahead"),
    Mutation("eq5_without_sqrt", "fingerexo_cli/sim/metrics.py",
             "float(np.sqrt(np.mean(np.var(exo_deg, axis=0))))", "float(np.mean(np.var(exo_deg, axis=0)))",
             "Eq. 5 without its square root"),
    Mutation("eq4_max_for_mean", "fingerexo_cli/sim/metrics.py",
             'out["finger_angle_error_deg"] = float(np.mean(rms[primary_idx]))',
             'out["finger_angle_error_deg"] = float(np.max(rms[primary_idx]))', "Eq. 4 with max for mean"),
    Mutation("eq6_mean_for_rms", "fingerexo_cli/sim/metrics.py",
             'out["joint_reaction_N"] = float(np.mean(_rms(magnitude)))',
             'out["joint_reaction_N"] = float(np.mean(np.mean(magnitude, axis=0)))', "Eq. 6 with mean for RMS"),
    Mutation("pathology_bound_widens", "fingerexo_cli/config/pathology.py",
             "min(float(old_hi), float(hi))]", "float(hi)]", "pathology bounds widening instead of narrowing"),
    Mutation("resume_ignores_missing_series", "fingerexo_cli/batch/study.py",
             "            if record.get(\"series\") and case_id not in stored:\n                continue\n", "",
             "resume: a case whose series went missing is not run again"),
    Mutation("coulomb_half_strength", "fingerexo_cli/model/effects/joint.py",
             'plan.model.dof_frictionloss[dof_of(plan.model, location)] += p["f_Nm"]',
             'plan.model.dof_frictionloss[dof_of(plan.model, location)] += 0.5 * p["f_Nm"]',
             "discrepancy library: Coulomb friction at half strength",
             ("tests/workflows/diagnose/test_identify_independent.py",)),
    Mutation("tendon_friction_half_strength", "fingerexo_cli/model/effects/cable.py",
             'plan.cables.mu[plan.exotendons.index(location)] += p["mu"]',
             'plan.cables.mu[plan.exotendons.index(location)] += 0.5 * p["mu"]',
             "discrepancy library: tendon friction at half strength"),
)


def tests_importing(module: str, root: Path) -> list[str]:
    """Test files that import ``module`` (its dotted name appears in an import line)."""
    found = []
    for path in sorted((root / "tests").rglob("test_*.py")):
        text = path.read_text()
        if any(module in line for line in text.splitlines() if "import" in line):
            found.append(str(path.relative_to(root)))
    return found


def run(mutation: Mutation, keep: bool = False) -> dict:
    module = mutation.file[:-3].replace("/", ".")
    scratch = Path(tempfile.mkdtemp(prefix=f"mutation-{mutation.name}-"))
    try:
        shutil.copytree(ROOT, scratch / "repo", ignore=IGNORE, symlinks=True)
        repo = scratch / "repo"
        target = repo / mutation.file
        text = target.read_text()
        if text.count(mutation.old) != 1:
            return {"name": mutation.name, "what": mutation.what, "verdict": "stale (code not found)", "tests": 0,
                    "wall_s": 0.0}
        target.write_text(text.replace(mutation.old, mutation.new))
        tests = sorted(set(tests_importing(module, repo)) | set(mutation.tests))
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests],
                              cwd=repo, capture_output=True, text=True)
        wall = time.perf_counter() - start
        verdict = "killed" if proc.returncode == 1 else ("survived" if proc.returncode == 0 else f"rc {proc.returncode}")
        return {"name": mutation.name, "what": mutation.what, "verdict": verdict, "tests": len(tests), "wall_s": wall}
    finally:
        if not keep:
            shutil.rmtree(scratch, ignore_errors=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", help="mutation names")
    args = parser.parse_args()
    chosen = [m for m in MUTATIONS if not args.only or m.name in args.only]
    table = Table(title="named mutations: each must be killed by a test")
    for column in ("mutation", "what", "test files", "verdict", "s"):
        table.add_column(column)
    results = []
    for mutation in chosen:
        result = run(mutation)
        results.append(result)
        table.add_row(result["name"], result["what"], str(result["tests"]), result["verdict"], f"{result['wall_s']:.0f}")
    Console().print(table)
    return 0 if all(r["verdict"] == "killed" for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
