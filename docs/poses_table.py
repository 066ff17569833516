"""Where constant cable tensions hold a finger, and what the pose-path inputs sweep (Markdown on stdout).

For each model: the posture lattice of ``workflows/diagnose/poses.py`` (every 5 deg, 10 deg inside the
stops), how many postures the cables can hold at all (non-negative tensions that balance the passive
torques), how many of those the finger keeps when held there (every mode decaying at >= 0.5 /s), how those
fall into islands (connected on the lattice), and the joint ranges the identification matrix's trials
(seeds 11, 12: fitting; 13: held out) sweep under their planned tensions, with the tensions' peaks.

    python docs/poses_table.py [MJCF ...]        (default: models/finger_exo.xml)
"""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np
from scipy import ndimage

from fingerexo_cli.workflows.diagnose import poses
from fingerexo_cli.workflows.diagnose.matrix import FIT_SEEDS, HELDOUT_SEED
from fingerexo_cli.workflows.diagnose.run import exotendons_of
from fingerexo_cli.workflows.diagnose.synth import synthesize

ROOT = Path(__file__).resolve().parents[1]


def table(path: Path) -> str:
    model = mujoco.MjModel.from_xml_path(str(path))
    exo = exotendons_of(model)
    lattice = poses.stable_lattice(model, exo)
    reachable = np.isfinite(lattice.decay_per_s)
    islands, n_islands = ndimage.label(lattice.usable)
    sizes = sorted(np.bincount(islands.ravel())[1:].tolist(), reverse=True)
    lines = [f"**{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}** "
             f"({', '.join(lattice.joints)}; lattice every {poses.LATTICE_STEP_DEG:g} deg, "
             f"{poses.LIMIT_MARGIN_DEG:g} deg inside the stops)", "",
             "| postures | count | share |", "|---|---|---|",
             f"| on the lattice | {lattice.usable.size} | 100 % |",
             f"| the cables can hold (non-negative tensions) | {int(reachable.sum())} | "
             f"{100 * reachable.mean():.0f} % |",
             f"| ... where the finger stays (every mode decays at >= {poses.MIN_DECAY_PER_S:g} /s) | "
             f"{int(lattice.usable.sum())} | {100 * lattice.usable.mean():.0f} % |",
             f"| ... in islands of (largest first) | {', '.join(map(str, sizes[:5]))}"
             f"{' ...' if len(sizes) > 5 else ''} | {n_islands} islands |", ""]
    fastest = float(-np.min(lattice.decay_per_s[reachable])) if reachable.any() else float("nan")
    lines += [f"The fastest-growing mode among the held postures: {fastest:.0f} /s.", "",
              "| trial (seed) | " + " | ".join(f"{j} swept, deg" for j in lattice.joints) + " | peak tensions, N |",
              "|---|" + "---|" * (len(lattice.joints) + 1)]
    for seed in (*FIT_SEEDS, HELDOUT_SEED):
        role = "fitting" if seed in FIT_SEEDS else "held out"
        try:
            trial = synthesize(model, exo, 10.0, seed=seed, input_design="poses", settle_s=1.0)
        except poses.NoStablePath as error:
            lines.append(f"| {seed} ({role}) | " + " | ".join("-" for _ in lattice.joints) + f" | {error} |")
            continue
        swept = [f"{np.rad2deg(trial.angle_rad[j].min()):.0f} - {np.rad2deg(trial.angle_rad[j].max()):.0f}"
                 for j in lattice.joints]
        peaks = ", ".join(f"{e} {trial.tension_N[e].max():.1f}" for e in exo)
        lines.append(f"| {seed} ({role}) | " + " | ".join(swept) + f" | {peaks} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    paths = [Path(a).resolve() for a in argv] or [ROOT / "models" / "finger_exo.xml"]
    print("\n".join(table(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
