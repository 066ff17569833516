"""Measure the README's device-controller table on the default patient and print it as Markdown.

Every row is the healthy trial's first 2 s (MCP 0 -> 60 deg, PIP 0 -> 75 deg) on ``models/finger_exo.xml``
as shipped (the default patient: the plausible ensemble's central member), no reserve actuators, the
device at 1 kHz on the finger's joint angles; the same setup as ``tests/control/test_device_in_loop.py``.

    python docs/device_table.py            # about 2 min on 2 cores
"""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

from fingerexo_cli.batch.plan import read_trial_dict, trial_from_dict
from fingerexo_cli.config.pathology import recovery
from fingerexo_cli.paths import REPO_ROOT
from fingerexo_cli.sim.trial import run_trial

HEALTHY = REPO_ROOT / "configs" / "healthy.yaml"
BASE = ["trajectory.duration_s=2.0", "cmc.reserve_joints=[]", "device.rate_hz=1000", "device.angle_sensor=finger"]
IMPEDANCE = BASE + ["device.controller=impedance"]
CAPPED = ["excitation_bounds.FDSI=[0,0.15]", "cmc.error_limit_deg=30"]
AAN = BASE + ["device.controller=assist_as_needed", "device.gains.stiffness_Nm_per_rad=0.2",
              "device.gains.max_stiffness_Nm_per_rad=0.4", "cmc.error_limit_deg=30"]

ROWS = [
    ("impedance K = 0.2 N m/rad, healthy", IMPEDANCE + ["device.gains.stiffness_Nm_per_rad=0.2"], None),
    ("impedance K = 0.5, healthy", IMPEDANCE + ["device.gains.stiffness_Nm_per_rad=0.5"], None),
    ("impedance K = 1.0, healthy", IMPEDANCE + ["device.gains.stiffness_Nm_per_rad=1.0"], None),
    ("impedance K = 0 (the cables at their 0.5 N floor)", IMPEDANCE + ["device.gains.stiffness_Nm_per_rad=0"], None),
    ("impedance K = 0.2, weak FDSI (F0 x 0.5)", IMPEDANCE + ["device.gains.stiffness_Nm_per_rad=0.2",
                                                              "muscles.FDSI.f0_scale=0.5"], None),
    ("impedance K = 0.2, FDSI excitation <= 0.15", IMPEDANCE + ["device.gains.stiffness_Nm_per_rad=0.2"] + CAPPED, None),
    ("impedance K = 0.2, FDSI <= 0.15 and F0 x 0.5", IMPEDANCE + ["device.gains.stiffness_Nm_per_rad=0.2",
                                                                   "muscles.FDSI.f0_scale=0.5"] + CAPPED, None),
    ("assist-as-needed, recovery 15 %", AAN, 0.15),
    ("assist-as-needed, recovery 85 %", AAN, 0.85),
]


def measure(row: tuple[str, list[str], float | None]) -> dict:
    label, overrides, level = row
    data = read_trial_dict(HEALTHY, overrides)
    if level is not None:
        data = recovery(data, level=level).trial
    metrics = run_trial(trial_from_dict(data, HEALTHY, HEALTHY.parent), want_series=False).metrics
    return {"label": label, **metrics}


def main() -> None:
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(measure, ROWS))
    revision = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                              text=True).stdout.strip()
    print("| trial | status | RMS MCP, PIP, DIP (°) | device tension (N) | device \\|torque\\| (N m) "
          "| patient excitation | stop's share |")
    print("|---|---|---|---|---|---|---|")
    for m in results:
        status = m["status"] if m["status"] == "ok" else f"{m['status']}: {m['reason']}"
        rms = ", ".join(f"{m[f'rms_deg_{j}']:.2f}" for j in ("mcp", "pip", "dip"))
        tension = f"{m['device_mean_tension_N']:.2f}"
        if m.get("device_mean_stiffness_Nm_per_rad") is not None and "assist" in m["label"]:
            tension += f" (stiffness {m['device_mean_stiffness_Nm_per_rad']:.2f})"
        print(f"| {m['label']} | {status} | {rms} | {tension} | {m['device_mean_torque_Nm']:.4f} | "
              f"{m['patient_mean_excitation']:.3f} | {m.get('limit_torque_share', float('nan')):.3f} |")
    print(f"\nThe healthy trial's first 2 s, 1 kHz, no reserves, on `models/finger_exo.xml` at {revision}.")


if __name__ == "__main__":
    sys.exit(main())
