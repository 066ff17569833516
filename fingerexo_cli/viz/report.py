"""Plots from stored results only (never reruns a simulation).

* Heatmaps (paper Figs 8, 9, 11): a metric over k3 (x) x k4 (y), one panel per (k1, k2), infeasible
  cells blank, a colour bar with units. A table with one (k1, k2) gets the three metrics side by side
  (Fig 14).
* Time series (Figs 10, 12, 13, 15-19) of a trial, a study case or an experiment variant: joint angles
  against the reference, joint reaction forces, actuator forces and excitations.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from fingerexo_cli.errors import DataError  # noqa: E402
from fingerexo_cli.io.store import claimed_folder, save_figure  # noqa: E402

HEATMAP_METRICS = {
    "exo_angle_metric_deg": ("exoskeleton joint angle metric (Eq. 5)", "deg", "fig08_exo_angle_metric.png"),
    "finger_angle_error_deg": ("finger joint angle error metric (Eq. 4)", "deg", "fig09_finger_angle_error.png"),
    "joint_reaction_N": ("finger joint reaction metric (Eq. 6)", "N", "fig11_joint_reaction.png"),
}


def _read_table(folder: Path) -> pd.DataFrame:
    path = folder / "metrics.parquet"
    if not path.is_file():
        raise DataError(f"{path}: not found (run `fingerexo sweep` or `fingerexo run` first)")
    try:
        return pd.read_parquet(path)
    except Exception as exc:
        raise DataError(f"{path}: not a readable Parquet table ({type(exc).__name__})") from None


def heatmap(table: pd.DataFrame, metric: str, out: Path) -> Path:
    """One panel per (k1, k2): ``metric`` over k3 x k4, infeasible cells blank."""
    label, unit, _ = HEATMAP_METRICS.get(metric, (metric, "", ""))
    k1s, k2s = sorted(table["k1"].unique()), sorted(table["k2"].unique())
    k3s, k4s = sorted(table["k3"].unique()), sorted(table["k4"].unique())
    ok = table["status"] == "ok"
    values = table[metric].where(ok)
    finite = values[np.isfinite(values)]
    vmin, vmax = (finite.min(), finite.max()) if len(finite) else (0.0, 1.0)
    fig, axes = plt.subplots(len(k2s), len(k1s), figsize=(3.2 * len(k1s) + 1.2, 2.9 * len(k2s)),
                             squeeze=False, sharex=True, sharey=True)
    image = None
    letters = iter("abcdefghijklmnopqrstuvwxyz")
    for row, k2 in enumerate(k2s):
        for col, k1 in enumerate(k1s):
            ax = axes[row, col]
            grid = np.full((len(k4s), len(k3s)), np.nan)
            sub = table[(table["k1"] == k1) & (table["k2"] == k2)]
            for _, r in sub.iterrows():
                if r["status"] == "ok" and np.isfinite(r[metric]):
                    grid[k4s.index(r["k4"]), k3s.index(r["k3"])] = r[metric]
            image = ax.imshow(grid, origin="lower", aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis",
                              extent=(k3s[0] - 25, k3s[-1] + 25, k4s[0] - 25, k4s[-1] + 25))
            ax.set_title(f"({next(letters)}) k1 = {k1:g}, k2 = {k2:g}", fontsize=9)
            if row == len(k2s) - 1:
                ax.set_xlabel("k3 (N/m)")
            if col == 0:
                ax.set_ylabel("k4 (N/m)")
    fig.colorbar(image, ax=axes, shrink=0.8, label=f"{label} ({unit})")
    fig.suptitle(f"{label}; blank: infeasible", fontsize=10)
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return out


def chosen_design_panels(table: pd.DataFrame, out: Path) -> Path:
    """Fig 14: the three metrics over k3 x k4 for a single (k1, k2)."""
    k3s, k4s = sorted(table["k3"].unique()), sorted(table["k4"].unique())
    metrics = {m: v for m, v in HEATMAP_METRICS.items() if m in table.columns}
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.4 * len(metrics), 3.6), squeeze=False)
    for ax, (metric, (label, unit, _)) in zip(axes[0], metrics.items()):
        grid = np.full((len(k4s), len(k3s)), np.nan)
        for _, r in table.iterrows():
            if r["status"] == "ok":
                grid[k4s.index(r["k4"]), k3s.index(r["k3"])] = r[metric]
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis",
                       extent=(k3s[0] - 25, k3s[-1] + 25, k4s[0] - 25, k4s[-1] + 25))
        fig.colorbar(im, ax=ax, label=unit)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("k3 (N/m)")
        ax.set_ylabel("k4 (N/m)")
    k1, k2 = table["k1"].iloc[0], table["k2"].iloc[0]
    fig.suptitle(f"k1 = {k1:g}, k2 = {k2:g} N/m; blank: infeasible", fontsize=10)
    fig.tight_layout()
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return out


def _groups(path: Path) -> dict[str, h5py.Group]:
    f = h5py.File(path, "r")
    if "time_s" in f:
        return {"trial": f}
    return {name: f[name] for name in f if isinstance(f[name], h5py.Group)}


def _columns(dataset) -> list[str]:
    raw = dataset.attrs.get("columns")
    return json.loads(raw) if raw is not None else [str(i) for i in range(dataset.shape[1])]


def time_series(group: h5py.Group, title: str, out: Path) -> Path:
    """Angles vs reference (Fig 10), joint reactions (Fig 12), forces (Figs 13, 15, 18, 19), excitations (16)."""
    t = group["time_s"][()]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5))
    ax = axes[0, 0]
    q, q_ref = group["q_rad"][()], group["q_ref_rad"][()]
    for k, name in enumerate(_columns(group["q_rad"])):
        line, = ax.plot(t, np.rad2deg(q[:, k]), label=f"{name}")
        ax.plot(t, np.rad2deg(q_ref[:, k]), "--", color=line.get_color(), lw=0.8)
    ax.set(title="joint angles (dashed: reference)", xlabel="time (s)", ylabel="angle (deg)")
    ax.legend(fontsize=7, ncol=2)
    ax = axes[0, 1]
    if "joint_reaction_N" in group:
        reaction = np.linalg.norm(group["joint_reaction_N"][()], axis=2)
        for k, name in enumerate(_columns(group["joint_reaction_N"])):
            ax.plot(t, reaction[:, k], label=name)
        ax.legend(fontsize=7)
    ax.set(title="joint reaction force magnitude", xlabel="time (s)", ylabel="force (N)")
    ax = axes[1, 0]
    force = group["force_N"][()]
    for k, name in enumerate(_columns(group["force_N"])):
        ax.plot(t, force[:, k], label=name)
    ax.set(title="actuator (muscle / exotendon) tension", xlabel="time (s)", ylabel="force (N)")
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1, 1]
    excitation = group["excitation"][()]
    for k, name in enumerate(_columns(group["excitation"])):
        ax.plot(t, excitation[:, k], label=name)
    ax.set(title="excitation", xlabel="time (s)", ylabel="excitation (0-1)")
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, out, dpi=100)
    plt.close(fig)
    return out


def plot_results(folder: Path, cases: list[str] | None = None, out: Path | None = None) -> list[Path]:
    """All plots a results folder supports: heatmaps when the table sweeps k1-k4, time series of the
    chosen cases (default: the first few, or the run's trial / the experiment's variants)."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder / "plots"
    table = _read_table(folder)
    with claimed_folder(out, "plot") as out:
        written = []
        if {"k1", "k2", "k3", "k4"} <= set(table.columns) and table["k3"].nunique() > 1 and table["k4"].nunique() > 1:
            if table["k1"].nunique() == 1 and table["k2"].nunique() == 1:
                written.append(chosen_design_panels(table, out / "fig14_chosen_k1_k2.png"))
            else:
                for metric, (_, _, name) in HEATMAP_METRICS.items():
                    if metric in table.columns:      # a model without exoskeleton joints has no Eq. 5 metric
                        written.append(heatmap(table, metric, out / name))
        series_path = folder / "series.h5"
        if series_path.is_file():
            groups = _groups(series_path)
            names = cases or list(groups)[:4]
            for name in names:
                if name not in groups:
                    raise DataError(f"{series_path}: no case or variant '{name}' (have: {', '.join(list(groups)[:10])} ...)")
                label = name
                if "case_id" in table.columns and name in set(table["case_id"]):
                    row = table[table["case_id"] == name].iloc[0]
                    label = name + ": " + ", ".join(f"{k} = {row[k]:g}" for k in ("k1", "k2", "k3", "k4") if k in row)
                written.append(time_series(groups[name], label, out / f"series_{name}.png"))
    return written
