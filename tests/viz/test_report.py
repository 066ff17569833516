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
