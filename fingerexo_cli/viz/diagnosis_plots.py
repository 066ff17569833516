"""The figure of ``fingerexo diagnose`` (matplotlib, Agg): per output channel, the measured angle, the
nominal model's and the augmented model's replays, titled with the named effects and the gap."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fingerexo_cli.io.measured import MeasuredTrial  # noqa: E402
from fingerexo_cli.io.store import save_figure  # noqa: E402


def plot_report(trial: MeasuredTrial, nominal: dict, augmented: dict, outputs: list[str], report: dict,
                path: Path) -> Path:
    fig, axes = plt.subplots(len(outputs), 1, figsize=(9, 1.7 * len(outputs) + 0.8), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, j in zip(axes, outputs):
        ax.plot(trial.time_s, np.rad2deg(trial.angle_rad[j]), color="0.6", lw=2.5, label="measured")
        ax.plot(trial.time_s, np.rad2deg(nominal[j]), color="tab:red", lw=1, label="nominal model")
        ax.plot(trial.time_s, np.rad2deg(augmented[j]), color="tab:blue", lw=1, ls="--", label="augmented model")
        ax.set_ylabel(f"{j} (deg)")
    axes[0].legend(loc="upper right", ncol=3, fontsize=8)
    axes[-1].set_xlabel("time (s)")
    named = ", ".join(f"{e['name']} at {e['location']}" for e in report["effect"]) or "none"
    fig.suptitle(f"{trial.path.name}: named {named}; gap {np.rad2deg(report['gap_before']):.2f} -> "
                 f"{np.rad2deg(report['gap_after']):.2f} deg RMS", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path
