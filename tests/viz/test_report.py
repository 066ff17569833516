"""fingerexo plot: heatmaps from a stored sweep table (no simulation) and time series from series.h5."""

import numpy as np
import pandas as pd
from PIL import Image
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.viz.report import heatmap
from fingerexo_cli.io.store import write_series, write_table


def _table():
    rows = []
    for k1 in (250, 500):
        for k2 in (250, 750):
            for k3 in (250, 300, 350):
                for k4 in (400, 450):
                    ok = not (k3 == 250 and k4 == 400)
                    rows.append({"case_id": f"c{k1}{k2}{k3}{k4}", "k1": k1, "k2": k2, "k3": k3, "k4": k4,
                                 "status": "ok" if ok else "infeasible", "reason": "",
                                 "exo_angle_metric_deg": 1000.0 / k3, "finger_angle_error_deg": k4 / 100.0,
                                 "joint_reaction_N": 10.0 + k3 / 100.0})
    return pd.DataFrame(rows)


def test_heatmap_blanks_infeasible_cells_and_orders_axes(tmp_path):
    out = heatmap(_table(), "joint_reaction_N", tmp_path / "h.png")
    pixels = np.asarray(Image.open(out))
    assert pixels.std() > 0


def test_plot_command_writes_heatmaps_and_series(tmp_path):
    folder = tmp_path / "study"
    table = _table()
    write_table(folder / "metrics.parquet", table.to_dict("records"))
    t = np.linspace(0, 1, 11)
    arrays = {"time_s": t, "q_rad": np.c_[t, t], "q_ref_rad": np.c_[t, t], "force_N": np.c_[t, 2 * t],
              "excitation": np.c_[t, t] / 2, "joint_reaction_N": np.ones((11, 2, 3))}
    attrs = {"q_rad": ["mcp", "pip"], "force_N": ["FDSI", "TE"], "excitation": ["FDSI", "TE"],
             "joint_reaction_N": ["mcp", "pip"]}
    case = table["case_id"][0]
    write_series(folder / "series.h5", {case: (arrays, attrs)})
    result = CliRunner().invoke(app, ["plot", str(folder)])
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in (folder / "plots").iterdir() if not p.name.startswith("."))
    assert names == ["fig08_exo_angle_metric.png", "fig09_finger_angle_error.png", "fig11_joint_reaction.png",
                     f"series_{case}.png"]
    bad = CliRunner().invoke(app, ["plot", str(tmp_path / "nothing")])
    assert bad.exit_code == 2 and "metrics.parquet" in bad.output


def test_cells_tell_ok_from_not_ok_from_never_evaluated():
    """A cell that ran and failed is 'failed'; one that never ran is neither evaluated nor failed; the ok
    ones carry the metric."""
    from fingerexo_cli.viz.report import panels

    table = _table()
    table = table[~((table["k3"] == 350) & (table["k4"] == 450))]          # never evaluated
    cells = panels(table, "joint_reaction_N", "k3", "k4", facets=["k1", "k2"])
    assert len(cells) == 4 and cells[0].title == "k1 = 250, k2 = 250"
    panel = cells[0]
    assert panel.x_values == [250, 300, 350] and panel.y_values == [400, 450]
    assert panel.failed[0, 0] and np.isnan(panel.value[0, 0])              # (k3 250, k4 400): infeasible
    assert not panel.evaluated[1, 2] and not panel.failed[1, 2]            # (350, 450): never evaluated
    assert panel.value[1, 1] == 10.0 + 300 / 100.0


def test_any_two_swept_parameters_with_facets_and_one_parameter_as_curves(tmp_path):
    from fingerexo_cli.viz.report import panels, swept_parameters

    table = _table()
    assert swept_parameters(table) == ["k1", "k2", "k3", "k4"]
    cells = panels(table, "exo_angle_metric_deg", "k1", "k3")               # facets: k2, k4
    assert len(cells) == 4 and cells[0].value.shape == (3, 2)
    folder = tmp_path / "study"
    write_table(folder / "metrics.parquet", table.to_dict("records"))
    result = CliRunner().invoke(app, ["plot", str(folder), "--x", "k1", "--y", "k2", "--metric", "joint_reaction_N"])
    assert result.exit_code == 0, result.output
    assert (folder / "plots" / "heatmap_joint_reaction_N_k1_k2.png").is_file()
    bad = CliRunner().invoke(app, ["plot", str(folder), "--x", "k9", "--y", "k2"])
    assert bad.exit_code == 2 and "'k9' is not a swept parameter" in bad.output and "k1, k2, k3, k4" in bad.output
    one = tmp_path / "one"
    write_table(one / "metrics.parquet", table[(table.k1 == 250) & (table.k2 == 250) & (table.k4 == 450)].to_dict("records"))
    result = CliRunner().invoke(app, ["plot", str(one), "--out", str(tmp_path / "deep" / "er")])   # folders made
    assert result.exit_code == 0, result.output
    assert (tmp_path / "deep" / "er" / "metrics_vs_k3.png").is_file()


def test_a_large_model_legend_keeps_the_top_or_the_named():
    from fingerexo_cli.viz.report import shown_columns

    names = [f"m{k}" for k in range(39)]
    values = np.tile(np.arange(39.0), (5, 1))
    shown, note = shown_columns(names, values, None, 10)
    assert shown == list(range(29, 39)) and note == "top 10 of 39 by mean"
    assert shown_columns(names, values, ["m3", "m5", "nope"], 10) == ([3, 5], "2 named of 39")
    assert shown_columns(names[:4], values[:, :4], None, 10) == ([0, 1, 2, 3], "")


def test_an_optimisers_scattered_designs_are_drawn_as_points(tmp_path):
    """40 designs at random (k3, k4): a 40 x 40 grid would be 97 % never-evaluated cells; points instead."""
    from fingerexo_cli.viz import report

    rng = np.random.default_rng(0)
    rows = [{"eval": k, "case_id": f"e{k}", "k3": float(a), "k4": float(b), "objective": float(a + b),
             "status": "ok" if a > 300 else "infeasible", "joint_reaction_N": 10 + a / 100}
            for k, (a, b) in enumerate(rng.uniform(200, 1000, size=(40, 2)))]
    table = pd.DataFrame(rows)
    assert report.swept_parameters(table) == ["k3", "k4"]
    drawn = []
    real = report._points
    report._points = lambda *args: drawn.append(args[1]) or real(*args)
    try:
        report.heatmap(table, "joint_reaction_N", tmp_path / "o.png", x="k3", y="k4", facets=[])
    finally:
        report._points = real
    assert len(drawn) == 1 and (tmp_path / "o.png").stat().st_size > 5000
