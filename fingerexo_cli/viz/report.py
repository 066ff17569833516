"""Plots from stored results only (never reruns a simulation).

* Heatmaps: a metric over any two swept parameters (``x``, ``y``), one panel per combination of the
  other swept parameters (facets), a colour bar with units. Cells of designs that ran but are not ``ok``
  (infeasible, reserve-limited, error) are grey with a cross; cells never evaluated stay white. The
  paper's figures are the case x = k3, y = k4, facets k1, k2 (Figs 8, 9, 11); a table with one (k1, k2)
  gets the three metrics side by side (Fig 14). A sparse table (an optimiser's designs, where most cells
  of the grid were never evaluated) is drawn as points instead.
* Time series (Figs 10, 12, 13, 15-19) of a trial, a study case or an experiment variant: joint angles
  against the reference, joint reaction forces, actuator forces and excitations; with many actuators (a
  hand's 39) the legend keeps the ``top`` by mean force, or the ones named.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from fingerexo_cli.errors import DataError, SpecError  # noqa: E402
from fingerexo_cli.io.store import committed_folder, final_path, save_figure  # noqa: E402

RESULT_COLUMNS = ("status", "objective")     # the first result column of a sweep's / an optimiser's table
DEFAULT_TOP = 10
SPARSE_FILL = 0.5          # fewer evaluated cells than this share of the grid: draw points, not a heatmap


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


def swept_parameters(table: pd.DataFrame) -> list[str]:
    """The design columns of a results table (between ``case_id`` and the first result column) that take
    more than one value."""
    columns = list(table.columns)
    start = columns.index("case_id") + 1 if "case_id" in columns else 0
    end = min([columns.index(c) for c in RESULT_COLUMNS if c in columns] or [len(columns)])
    return [c for c in columns[start:end] if pd.api.types.is_numeric_dtype(table[c]) and table[c].nunique() > 1]


@dataclass
class Panel:
    """One panel of a heatmap: ``value[y, x]`` the metric where the design ran ok (NaN elsewhere),
    ``failed`` where it ran and is not ok, ``evaluated`` where it ran at all."""

    title: str
    x_values: list
    y_values: list
    value: np.ndarray
    failed: np.ndarray
    evaluated: np.ndarray


def panels(table: pd.DataFrame, metric: str, x: str, y: str, facets: list[str] | None = None) -> list[Panel]:
    """The cells of ``metric`` over ``x`` x ``y``, one :class:`Panel` per combination of ``facets`` (default:
    the other swept parameters). A cell with several rows (parameters that are not facets) averages
    its ok values; it is failed when none of them is ok."""
    for name in (x, y, metric):
        if name not in table.columns:
            raise SpecError(f"plot: no column {name!r} in the table (swept: {', '.join(swept_parameters(table)) or 'none'})")
    facets = [f for f in swept_parameters(table) if f not in (x, y)] if facets is None else facets
    xs, ys = sorted(table[x].unique()), sorted(table[y].unique())
    ok = (table["status"] == "ok") & np.isfinite(pd.to_numeric(table[metric], errors="coerce"))
    combos = list(itertools.product(*[sorted(table[f].unique()) for f in facets])) or [()]
    out = []
    for combo in combos:
        sub = table
        for f, v in zip(facets, combo):
            sub = sub[sub[f] == v]
        value = np.full((len(ys), len(xs)), np.nan)
        failed = np.zeros((len(ys), len(xs)), dtype=bool)
        evaluated = np.zeros((len(ys), len(xs)), dtype=bool)
        for (xv, yv), cell in sub.groupby([x, y]):
            i, j = ys.index(yv), xs.index(xv)
            evaluated[i, j] = True
            good = cell[ok.loc[cell.index]]
            if len(good):
                value[i, j] = float(pd.to_numeric(good[metric]).mean())
            else:
                failed[i, j] = True
        title = ", ".join(f"{f} = {v:g}" for f, v in zip(facets, combo))
        out.append(Panel(title, xs, ys, value, failed, evaluated))
    return out


def heatmap(table: pd.DataFrame, metric: str, out: Path, x: str = "k3", y: str = "k4",
            facets: list[str] | None = None) -> Path:
    """``metric`` over ``x`` x ``y`` (default the paper's k3 x k4, facets k1, k2): see the module docstring."""
    label, unit, _ = HEATMAP_METRICS.get(metric, (metric, "", ""))
    if facets is None and (x, y) == ("k3", "k4"):
        facets = [f for f in ("k1", "k2") if f in table.columns]
    cells = panels(table, metric, x, y, facets)
    finite = np.concatenate([p.value[np.isfinite(p.value)] for p in cells])
    vmin, vmax = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    n_cols = min(4, len(cells))
    n_rows = -(-len(cells) // n_cols)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(3.4 * n_cols + 1.2, 3.0 * n_rows), squeeze=False,
                             sharex=True, sharey=True)
    letters = iter("abcdefghijklmnopqrstuvwxyz" * 10)
    sparse = all(p.evaluated.mean() < SPARSE_FILL and p.evaluated.size > 64 for p in cells)
    image = None
    for ax, panel in zip(axes.flat, cells):
        if sparse:
            image = _points(ax, table, panel, metric, x, y, vmin, vmax)
        else:
            image = _cells(ax, panel, vmin, vmax)
        ax.set_title(f"({next(letters)}) {panel.title}" if panel.title else "", fontsize=9)
    for ax in axes.flat[len(cells):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel(_axis_label(x))
    for ax in axes[:, 0]:
        ax.set_ylabel(_axis_label(y))
    fig.colorbar(image, ax=axes, shrink=0.8, label=f"{label} ({unit})" if unit else label)
    what = ("points: evaluated designs; grey x: not ok (infeasible, reserve-limited, error)" if sparse else
            "grey x: ran, not ok (infeasible, reserve-limited, error); white: never evaluated")
    fig.suptitle(f"{label}; {what}", fontsize=9)
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return out


def _axis_label(name: str) -> str:
    return f"{name} (N/m)" if name in ("k1", "k2", "k3", "k4") else name


def _cells(ax, panel: Panel, vmin: float, vmax: float):
    """Categorical axes (the swept values in order): colour where ok, grey and a cross where not ok."""
    image = ax.imshow(panel.value, origin="lower", aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis")
    grey = np.where(panel.failed, 1.0, np.nan)
    ax.imshow(grey, origin="lower", aspect="auto", cmap="Greys", vmin=0, vmax=2.5)
    rows, cols = np.nonzero(panel.failed)
    ax.plot(cols, rows, "x", color="0.25", markersize=6, linestyle="none")
    ax.set_xticks(range(len(panel.x_values)), [f"{v:g}" for v in panel.x_values], fontsize=7,
                  rotation=45 if len(panel.x_values) > 6 else 0)
    ax.set_yticks(range(len(panel.y_values)), [f"{v:g}" for v in panel.y_values], fontsize=7)
    return image


def _points(ax, table: pd.DataFrame, panel: Panel, metric: str, x: str, y: str, vmin: float, vmax: float):
    """An optimiser's designs: one point per evaluation, coloured where ok, a grey cross where not."""
    ok = (table["status"] == "ok") & np.isfinite(pd.to_numeric(table[metric], errors="coerce"))
    image = ax.scatter(table.loc[ok, x], table.loc[ok, y], c=table.loc[ok, metric], cmap="viridis", vmin=vmin,
                       vmax=vmax, s=18)
    ax.scatter(table.loc[~ok, x], table.loc[~ok, y], marker="x", color="0.4", s=18)
    return image


def chosen_design_panels(table: pd.DataFrame, out: Path) -> Path:
    """Fig 14: the three metrics over k3 x k4 for a single (k1, k2)."""
    metrics = {m: v for m, v in HEATMAP_METRICS.items() if m in table.columns}
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.4 * len(metrics), 3.6), squeeze=False)
    for ax, (metric, (label, unit, _)) in zip(axes[0], metrics.items()):
        panel = panels(table, metric, "k3", "k4", facets=[])[0]
        finite = panel.value[np.isfinite(panel.value)]
        image = _cells(ax, panel, *((finite.min(), finite.max()) if finite.size else (0.0, 1.0)))
        fig.colorbar(image, ax=ax, label=unit)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("k3 (N/m)")
        ax.set_ylabel("k4 (N/m)")
    k1, k2 = table["k1"].iloc[0], table["k2"].iloc[0]
    fig.suptitle(f"k1 = {k1:g}, k2 = {k2:g} N/m; grey x: not ok; white: never evaluated", fontsize=10)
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


def shown_columns(names: list[str], values: np.ndarray, select: list[str] | None, top: int) -> tuple[list[int], str]:
    """Which columns a panel draws: the ones named in ``select`` (those present), else all when there are
    at most ``top``, else the ``top`` largest by mean |value|; and a note for the legend's title."""
    if select:
        chosen = [k for k, n in enumerate(names) if n in select]
        return chosen, f"{len(chosen)} named of {len(names)}"
    if len(names) <= top:
        return list(range(len(names))), ""
    order = np.argsort(-np.nanmean(np.abs(values), axis=0))[:top]
    return sorted(int(k) for k in order), f"top {top} of {len(names)} by mean"


def _legend(ax, note: str, ncol: int = 2) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, ncol=ncol, title=note or None, title_fontsize=7)


def time_series(group: h5py.Group, title: str, out: Path, select: list[str] | None = None,
                top: int = DEFAULT_TOP) -> Path:
    """Angles vs reference (Fig 10), joint reactions (Fig 12), forces (Figs 13, 15, 18, 19), excitations (16);
    ``select`` names the joints/actuators to draw, else at most ``top`` per panel (by mean value)."""
    t = group["time_s"][()]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5))
    ax = axes[0, 0]
    q, q_ref = group["q_rad"][()], group["q_ref_rad"][()]
    shown, note = shown_columns(_columns(group["q_rad"]), q_ref, select, top)
    for k in shown:
        line, = ax.plot(t, np.rad2deg(q[:, k]), label=_columns(group["q_rad"])[k])
        ax.plot(t, np.rad2deg(q_ref[:, k]), "--", color=line.get_color(), lw=0.8)
    ax.set(title="joint angles (dashed: reference)", xlabel="time (s)", ylabel="angle (deg)")
    _legend(ax, note)
    ax = axes[0, 1]
    if "joint_reaction_N" in group:
        reaction = np.linalg.norm(group["joint_reaction_N"][()], axis=2)
        names = _columns(group["joint_reaction_N"])
        shown, note = shown_columns(names, reaction, select, top)
        for k in shown:
            ax.plot(t, reaction[:, k], label=names[k])
        _legend(ax, note, 1)
    ax.set(title="joint reaction force magnitude", xlabel="time (s)", ylabel="force (N)")
    for ax, key, label, unit in ((axes[1, 0], "force_N", "actuator (muscle / exotendon) tension", "force (N)"),
                                 (axes[1, 1], "excitation", "excitation", "excitation (0-1)")):
        if key in group and group[key].ndim == 2:
            values, names = group[key][()], _columns(group[key])
            shown, note = shown_columns(names, values, select, top)
            for k in shown:
                ax.plot(t, values[:, k], label=names[k])
            _legend(ax, note)
        ax.set(title=label, xlabel="time (s)", ylabel=unit)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, out, dpi=100)
    plt.close(fig)
    return out


def plot_results(folder: Path, cases: list[str] | None = None, out: Path | None = None, x: str | None = None,
                 y: str | None = None, metrics: list[str] | None = None, select: list[str] | None = None,
                 top: int = DEFAULT_TOP) -> list[Path]:
    """All plots a results folder supports: heatmaps of ``metrics`` (default: the paper's Eq. 4-6 metrics
    the table has) over ``x`` x ``y`` (default: k3 x k4 for a k1-k4 sweep, else the first two swept
    parameters; facets for the rest; one swept parameter: the metric against it), and time series of the
    chosen cases (default: the first few, or the run's trial / the experiment's variants)."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder / "plots"
    table = _read_table(folder)
    swept = swept_parameters(table)
    if (x is None) != (y is None):
        raise SpecError("plot: give both --x and --y, or neither")
    for name in (x, y):
        if name is not None and name not in swept:
            raise SpecError(f"plot: --x/--y {name!r} is not a swept parameter of {folder / 'metrics.parquet'} "
                            f"(swept: {', '.join(swept) or 'none'})")
    metrics = metrics or [m for m in HEATMAP_METRICS if m in table.columns]
    missing = [m for m in metrics if m not in table.columns]
    if missing:
        raise SpecError(f"plot: --metric {missing[0]!r} is not a column of {folder / 'metrics.parquet'}")
    with committed_folder(out, "plot") as out:
        written = []
        paper = x is None and {"k1", "k2", "k3", "k4"} <= set(table.columns) and {"k3", "k4"} <= set(swept)
        if paper and table["k1"].nunique() == 1 and table["k2"].nunique() == 1:
            written.append(chosen_design_panels(table, out / "fig14_chosen_k1_k2.png"))
        elif paper:
            for metric in metrics:        # a model without exoskeleton joints has no Eq. 5 metric
                name = HEATMAP_METRICS.get(metric, (0, 0, f"heatmap_{metric}.png"))[2]
                written.append(heatmap(table, metric, out / name))
        elif x is not None or len(swept) >= 2:
            x, y = (x, y) if x is not None else swept[:2]
            for metric in metrics:
                written.append(heatmap(table, metric, out / f"heatmap_{metric}_{x}_{y}.png", x=x, y=y))
        elif len(swept) == 1:
            written.append(metric_curves(table, metrics, swept[0], out / f"metrics_vs_{swept[0]}.png"))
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
                    label = name + ": " + ", ".join(f"{k} = {row[k]:g}" for k in swept if k in row)
                written.append(time_series(groups[name], label, out / f"series_{name}.png", select, top))
    return [final_path(p) for p in written]


def metric_curves(table: pd.DataFrame, metrics: list[str], x: str, out: Path) -> Path:
    """Each metric against the one swept parameter: ok designs joined by a line, the others as grey crosses."""
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.4), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        label, unit, _ = HEATMAP_METRICS.get(metric, (metric, "", ""))
        ordered = table.sort_values(x)
        ok = ordered["status"] == "ok"
        ax.plot(ordered.loc[ok, x], ordered.loc[ok, metric], "o-", ms=4)
        bad = ordered.loc[~ok, x]
        ax.plot(bad, np.full(len(bad), np.nanmin(ordered.loc[ok, metric]) if ok.any() else 0.0), "x", color="0.4")
        ax.set(xlabel=_axis_label(x), ylabel=f"{metric} ({unit})" if unit else metric, title=label)
    fig.suptitle("grey x: ran, not ok", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return out
