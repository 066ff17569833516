"""OpenSim round trips: files OpenSim writes (every header variant of its two writers, OpenSim 4 absolute
state labels) read here and tracked without a column map; files fingerexo writes read by OpenSim's own
file adapters. Tests that need the optional ``opensim`` package skip with the reason where it is absent."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from fingerexo_cli.batch.plan import load_trial
from fingerexo_cli.cli import app
from fingerexo_cli.model.build import build_model
from fingerexo_cli.io.opensim import coordinate_of, read_storage, select_columns
from fingerexo_cli.sim.reference import reference_from_spec
from fingerexo_cli.sim.trial import run_trial
from tests.conftest import CONFIGS, shared_path

runner = CliRunner()
ELBOW = ("external", "myoelbow", "myo_sim", "elbow", "myoelbow_2dof6muscles.xml")
ABSOLUTE = ["/jointset/r_shoulder/r_shoulder_elev/value", "/jointset/r_shoulder/r_shoulder_elev/speed",
            "/jointset/r_elbow/r_elbow_flex/value", "/jointset/r_elbow/r_elbow_flex/speed",
            "/forceset/BIClong/activation", "/forceset/BIClong/fiber_length"]


def _opensim():
    from fingerexo_cli.errors import SolverError
    from fingerexo_cli.workflows.compare_opensim import import_opensim

    try:
        opensim = import_opensim()
    except SolverError as exc:
        pytest.skip(f"the optional 'opensim' package cannot be imported ({exc}); install fingerexo[opensim]")
    opensim.Logger.setLevelString("error")
    return opensim


def _motion(t):
    """Shoulder 0.2 rad, elbow 0.3 -> 1.3 rad: a slow flexion, in radians."""
    return {"r_shoulder_elev": np.full_like(t, 0.2), "r_elbow_flex": 0.8 - 0.5 * np.cos(2 * np.pi * 0.5 * t)}


def _write_opensim4_states(path, t):
    """An OpenSim 4 states file as STOFileAdapter writes it (header keys, absolute labels), by hand."""
    q = _motion(t)
    rows = np.column_stack([t, q["r_shoulder_elev"], 0 * t, q["r_elbow_flex"], np.gradient(q["r_elbow_flex"], t),
                            np.full_like(t, 0.05), np.full_like(t, 0.12)])
    lines = ["inDegrees=no", "DataType=double", "version=3", "OpenSimVersion=4.6", "endheader",
             "\t".join(["time", *ABSOLUTE])] + ["\t".join(f"{v:.12g}" for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_absolute_labels_name_coordinates_and_nothing_else():
    assert coordinate_of("/jointset/r_elbow/r_elbow_flex/value") == "r_elbow_flex"
    assert coordinate_of("/jointset/r_elbow/r_elbow_flex/speed") is None
    assert coordinate_of("/forceset/BIClong/activation") is None
    assert coordinate_of("r_elbow_flex") == "r_elbow_flex"           # IK .mot / OpenSim 3 labels


def test_an_opensim4_states_file_is_tracked_without_a_column_map(tmp_path):
    model = shared_path(*ELBOW)
    states = _write_opensim4_states(tmp_path / "states.sto", np.linspace(0, 1, 121))
    storage = read_storage(states)
    assert select_columns(storage, None) == {"r_shoulder_elev": ABSOLUTE[0], "r_elbow_flex": ABSOLUTE[2]}
    assert select_columns(storage, {"r_elbow_flex": "r_elbow_flex"}) == {"r_elbow_flex": ABSOLUTE[2]}
    trial = tmp_path / "trial.yaml"
    trial.write_text(f"model: {model}\ntrajectory: {{file: {states}, start_s: 0, end_s: 0.5, filter_hz: 0}}\n"
                     "cmc: {reserve_torque_Nm: 1.0}\nexotendons: []\n")
    spec = load_trial(trial)
    reference = reference_from_spec(build_model(spec).trial.trajectory)      # defaults fitted to the model
    assert reference.joints == ["r_shoulder_elev", "r_elbow_flex"]
    np.testing.assert_allclose(reference.evaluate(0.25)[0][1], _motion(np.array([0.25]))["r_elbow_flex"][0], atol=1e-6)
    result = run_trial(spec)
    assert result.metrics["status"] == "ok", result.metrics["reason"]
    assert result.metrics["rms_deg_r_elbow_flex"] < 0.5          # weights defaulted for the file's coordinates


def test_every_header_variant_opensim_writes_reads_back(tmp_path):
    """OpenSim's two writers: STOFileAdapter (TimeSeriesTable; OpenSim 4 header, absolute or plain labels)
    and Storage.print (OpenSim 3 header with nRows/nColumns, a .mot in degrees); and the arm26 tutorial's
    inverse-kinematics .mot that OpenSim wrote."""
    opensim = _opensim()
    t = np.linspace(0, 1, 21)
    q = _motion(t)
    written = {}

    def table(labels, columns, in_degrees):
        out = opensim.TimeSeriesTable()
        names = opensim.StdVectorString()
        for label in labels:
            names.append(label)
        out.setColumnLabels(names)
        for k, time in enumerate(t):
            row = opensim.RowVector(len(labels), 0.0)
            for c, values in enumerate(columns):
                row[c] = float(values[k])
            out.appendRow(float(time), row)
        out.addTableMetaDataString("inDegrees", "yes" if in_degrees else "no")
        return out

    path = tmp_path / "absolute.sto"
    opensim.STOFileAdapter.write(table([ABSOLUTE[0], ABSOLUTE[2]], [q["r_shoulder_elev"], q["r_elbow_flex"]], False),
                                 str(path))
    written[path] = (False, {"r_shoulder_elev": q["r_shoulder_elev"], "r_elbow_flex": q["r_elbow_flex"]})
    path = tmp_path / "plain_degrees.sto"
    degrees = {k: np.rad2deg(v) for k, v in q.items()}
    opensim.STOFileAdapter.write(table(list(degrees), list(degrees.values()), True), str(path))
    written[path] = (True, degrees)
    path = tmp_path / "storage.mot"
    storage = opensim.Storage()
    storage.setName("motion")
    labels = opensim.ArrayStr()
    for label in ("time", *degrees):
        labels.append(label)
    storage.setColumnLabels(labels)
    for k, time in enumerate(t):
        storage.append(float(time), opensim.Vector([float(v[k]) for v in degrees.values()]))
    storage.setInDegrees(True)
    storage.printResult(storage, "storage", str(tmp_path), -1, ".mot")
    written[tmp_path / "storage.mot"] = (True, degrees)
    for path, (in_degrees, columns) in written.items():
        read = read_storage(path)
        assert read.in_degrees == in_degrees, path.name
        np.testing.assert_allclose(read.time, t, atol=1e-9)
        mapping = select_columns(read, None)
        for joint, values in columns.items():
            np.testing.assert_allclose(read.columns[mapping[joint]], values, rtol=1e-6, atol=1e-8)
    ik = read_storage(shared_path("peers", "opensim_arm26", "arm26_InverseKinematics.mot"))
    assert ik.in_degrees and {"r_shoulder_elev", "r_elbow_flex"} <= set(select_columns(ik, None))


def test_fingerexo_files_read_in_opensims_own_adapters(tmp_path):
    """A run's states (with fibre lengths and the end state), controls and forces, and an exported .mot,
    through OpenSim's TimeSeriesTable (STOFileAdapter) and Storage readers: same labels, rows and values."""
    opensim = _opensim()
    out = tmp_path / "run"
    ran = runner.invoke(app, ["run", str(CONFIGS / "healthy.yaml"), "--set", "trajectory.duration_s=0.2",
                              "--out", str(out), "--sto"])
    assert ran.exit_code == 0, ran.output
    exported = runner.invoke(app, ["export", str(out / "series.h5"), "--to", "mot", "--out", str(tmp_path / "m")])
    assert exported.exit_code == 0, exported.output
    for path in (out / "states.sto", out / "controls.sto", out / "actuator_forces.sto", tmp_path / "m" / "motion.mot"):
        ours = read_storage(path)
        table = opensim.TimeSeriesTable(str(path))
        labels = list(table.getColumnLabels())
        assert labels == ours.labels, path.name
        times = np.array([table.getIndependentColumn()[i] for i in range(table.getNumRows())])
        np.testing.assert_allclose(times, ours.time, atol=1e-9)
        column = table.getDependentColumn(labels[-1])
        np.testing.assert_allclose([column[i] for i in range(column.size())], ours.columns[labels[-1]], rtol=1e-6,
                                   atol=1e-9)
        storage = opensim.Storage(str(path))
        assert storage.getSize() == len(ours.time) and storage.isInDegrees() == ours.in_degrees
    states = read_storage(out / "states.sto")
    assert states.time[-1] == pytest.approx(0.2) and "FDSI.fiber_length" in states.labels
