"""Run every shipped example on MyoSuite's models (`configs/examples/*.yaml`, the models read from
`../shared/external/`) and print the docs' Markdown table: status, worst joint RMS, reserve ratio and wall
seconds per simulated second of each.

    python docs/examples_table.py
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from fingerexo_cli.batch.plan import load_trial
from fingerexo_cli.sim.trial import run_trial

EXAMPLES = Path(__file__).resolve().parents[1] / "configs" / "examples"


def measure(path: Path) -> dict:
    trial = load_trial(path)
    result = run_trial(trial, source=str(path), want_series=False)
    m = result.metrics
    tracked = [k for k in m if k.startswith("rms_deg_")]
    worst = max(tracked, key=lambda k: m[k])
    return {"config": path.name, "model": Path(trial.model).name, "status": m["status"],
            "worst": f"{m[worst]:.2f}° ({worst[len('rms_deg_'):]})", "reserve_ratio": m["reserve_ratio"],
            "speed": m["wall_s"] / m["sim_s"]}


def main() -> None:
    paths = sorted(EXAMPLES.glob("*.yaml"))
    with ProcessPoolExecutor(max_workers=2) as pool:
        rows = list(pool.map(measure, paths))
    print("| config | model | status | worst joint RMS | reserve ratio | wall s per simulated s |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| `{r['config']}` | `{r['model']}` | {r['status']} | {r['worst']} | {r['reserve_ratio']:.2g} | "
              f"{r['speed']:.3f} |")


if __name__ == "__main__":
    sys.exit(main())
