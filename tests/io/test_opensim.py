"""OpenSim storage files: reading (degrees and radians, OpenSim's split header), errors as one line with
exit code 2, writing and round trips, motion files as trial references, and ``run --sto``."""

import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.errors import DataError, SpecError
from fingerexo_cli.io.opensim import lowpass, read_storage, write_sto
from fingerexo_cli.sim.reference import motion_reference
from fingerexo_cli.batch.plan import load_trial
from tests.conftest import CONFIGS, MODELS

runner = CliRunner()
T = np.round(np.arange(0.0, 1.0 + 1e-9, 1 / 120), 8)      # 120 Hz, as OpenSim's IK output


def _motion_deg(t):
    return {"mcp": 30 - 30 * np.cos(np.pi * t), "pip": 20 * t ** 2}


def _write_mot(path, t, columns, in_degrees=True, header_extra=("Units are S.I. units",), sep="\t"):
    lines = ["Coordinates", "version=1", f"nRows={len(t)}", f"nColumns={len(columns) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}", *header_extra, "endheader",
             sep.join(["time", *columns])]
    for k, time in enumerate(t):
        lines.append(sep.join(f"{v:.8f}" for v in [time, *(columns[c][k] for c in columns)]))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_mot_in_degrees_and_in_radians_give_the_same_reference(tmp_path):
    deg = _motion_deg(T)
    a = _write_mot(tmp_path / "deg.mot", T, deg, in_degrees=True)
    b = _write_mot(tmp_path / "rad.mot", T, {k: np.deg2rad(v) for k, v in deg.items()}, in_degrees=False, sep="   ")
    sa, sb = read_storage(a), read_storage(b)
    assert sa.in_degrees and not sb.in_degrees and sa.name == "Coordinates"
    assert sa.labels == sb.labels == ["mcp", "pip"]
    np.testing.assert_allclose(sa.columns["mcp"], deg["mcp"], atol=1e-7)
    np.testing.assert_allclose(sb.columns["pip"], np.deg2rad(deg["pip"]), atol=1e-7)

    t = np.linspace(0.05, 0.95, 37)
    ra, rb = motion_reference(a, filter_hz=0), motion_reference(b, filter_hz=0)
    assert ra.joints == rb.joints == ["mcp", "pip"]
    for x, y, atol in zip(ra.evaluate(t), rb.evaluate(t), (1e-7, 1e-5, 1e-3)):   # 8-decimal files
        np.testing.assert_allclose(x, y, atol=atol)
    q, qd, qdd = ra.evaluate(t)                                   # radians and spline derivatives
    np.testing.assert_allclose(q[:, 0], np.deg2rad(30 - 30 * np.cos(np.pi * t)), atol=1e-6)
    np.testing.assert_allclose(qd[:, 0], np.deg2rad(30 * np.pi * np.sin(np.pi * t)), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(qdd[:, 0], np.deg2rad(30 * np.pi ** 2 * np.cos(np.pi * t)), rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(qdd[:, 1], np.deg2rad(40.0), rtol=1e-3)


def test_reference_time_range_is_shifted_to_start_at_zero_and_filtered(tmp_path):
    path = _write_mot(tmp_path / "m.mot", T, _motion_deg(T))
    ref = motion_reference(path, columns={"j1": "pip"}, filter_hz=6.0, start_s=0.25, end_s=0.75)
    assert ref.joints == ["j1"]
    q0 = ref.evaluate(0.0)[0]
    assert q0.shape == (1,) and q0[0] == pytest.approx(np.deg2rad(20 * 0.25 ** 2), abs=2e-3)
    noisy = np.sin(2 * np.pi * T) + 0.2 * np.sin(2 * np.pi * 40 * T)      # 1 Hz kept, 40 Hz removed
    _, filtered = lowpass(T, noisy, 6.0)
    mid = slice(20, -20)
    assert np.abs(filtered[mid] - np.sin(2 * np.pi * T[mid])).max() < 0.01
    with pytest.raises(DataError, match="not within the file"):
        motion_reference(path, start_s=0.5, end_s=2.0)


def test_opensim_states_header_split_after_time_is_read(tmp_path):
    path = tmp_path / "cmc_states.sto"
    path.write_text("UNKNOWN\nversion=1\nnRows=0\nnColumns=1\ninDegrees=no\nendheader\ntime\n"
                    "\t/jointset/r_elbow/r_elbow_flex/value\t/forceset/BRA/activation\n"
                    "      0.03000000\t      0.00446827\t      0.02\n      0.04\t0.005\t0.03\n")
    storage = read_storage(path)
    assert storage.labels == ["/jointset/r_elbow/r_elbow_flex/value", "/forceset/BRA/activation"]
    np.testing.assert_allclose(storage.time, [0.03, 0.04])


@pytest.mark.parametrize("body, what", [
    ("version=1\ninDegrees=yes\ntime\tmcp\n0\t1\n0.1\t2\n", "endheader"),
    ("inDegrees=yes\nendheader\ntime\tmcp\n0\t1\n0.1\t2\n0.1\t3\n", "does not increase"),
    ("inDegrees=yes\nendheader\ntime\tmcp\n0\t1\n0.1\t2\n0.05\t3\n", "does not increase"),
    ("inDegrees=yes\nendheader\ntime\tmcp\n0\t1\n0.1\tabc\n", "non-numeric"),
    ("inDegrees=yes\nendheader\ntime\tmcp\n0\t1\n0.1\n", "values for 2 columns"),
    ("inDegrees=yes\nendheader\nmcp\tpip\n0\t1\n", "must start with 'time'"),
    ("inDegrees=maybe\nendheader\ntime\tmcp\n0\t1\n", "inDegrees"),
])
def test_malformed_storage_is_one_line_naming_the_file(tmp_path, body, what):
    path = tmp_path / "bad.mot"
    path.write_text(body)
    with pytest.raises(DataError) as info:
        read_storage(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and what in message


def _trial_yaml(tmp_path, motion, extra=""):
    config = tmp_path / "trial.yaml"
    config.write_text(f"model: {MODELS / 'finger_exo.xml'}\ntrajectory:\n  file: {motion.name}\n{extra}"
                      "cmc: {weights: {mcp: 1000, pip: 1000}}\n")
    return config


@pytest.mark.parametrize("kind, what", [
    ("no_endheader", "endheader"),
    ("unknown_coordinate", "has no joint 'nope'"),
    ("non_increasing", "does not increase"),
])
def test_bad_motion_file_in_a_trial_exits_2_with_one_line(tmp_path, kind, what):
    motion = tmp_path / "motion.mot"
    cols = _motion_deg(T)
    if kind == "unknown_coordinate":
        cols = {"mcp": cols["mcp"], "nope": cols["pip"]}
    _write_mot(motion, T, cols)
    text = motion.read_text()
    if kind == "no_endheader":
        motion.write_text(text.replace("endheader\n", ""))
    elif kind == "non_increasing":
        lines = text.splitlines()
        lines[-1], lines[-2] = lines[-2], lines[-1]
        motion.write_text("\n".join(lines) + "\n")
    config = _trial_yaml(tmp_path, motion)
    with pytest.raises(DataError):
        load_trial(config)
    result = runner.invoke(app, ["run", str(config), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert str(motion) in lines[0] and what in lines[0]
    assert not (tmp_path / "out").exists()


def test_motion_file_spec_derives_the_time_range(tmp_path):
    motion = _write_mot(tmp_path / "motion.mot", T, _motion_deg(T))
    spec = load_trial(_trial_yaml(tmp_path, motion))
    tr = spec.trajectory
    assert tr.file == str(motion) and (tr.start_s, tr.end_s, tr.duration_s) == (0.0, 1.0, 1.0)
    assert tr.joints == {} and tr.coupled == {}
    spec = load_trial(_trial_yaml(tmp_path, motion), ["trajectory.start_s=0.2", "trajectory.duration_s=0.3"])
    assert spec.trajectory.end_s == pytest.approx(0.5) and spec.trajectory.duration_s == pytest.approx(0.3)
    with pytest.raises(SpecError, match="duration_s"):
        load_trial(_trial_yaml(tmp_path, motion), ["trajectory.end_s=0.5", "trajectory.duration_s=0.3"])
    with pytest.raises(SpecError, match="cannot be combined"):
        load_trial(_trial_yaml(tmp_path, motion, "  joints: {mcp: {amplitude_deg: 10}}\n"))
    with pytest.raises(SpecError, match="held_deg"):
        load_trial(_trial_yaml(tmp_path, motion, "  held_deg: {mcp: 0}\n"))
    # the dumped spec validates again to the same spec (manifests, studies)
    again = type(spec).model_validate(spec.model_dump(mode="json"))
    assert again == spec


def test_write_sto_round_trips_through_the_reader(tmp_path):
    t = np.linspace(0, 0.5, 11)
    cols = {"mcp": np.rad2deg(np.sin(t)), "mcp_u": np.rad2deg(np.cos(t)), "FDSI.activation": 0.02 + t}
    path = write_sto(tmp_path / "states.sto", t, cols, "states", in_degrees=True)
    text = path.read_text().splitlines()
    assert text[:6] == ["states", "version=1", "nRows=11", "nColumns=4", "inDegrees=yes", "endheader"]
    assert text[6].split("\t") == ["time", "mcp", "mcp_u", "FDSI.activation"]
    back = read_storage(path)
    assert back.name == "states" and back.in_degrees and back.labels == list(cols)
    np.testing.assert_allclose(back.time, t, atol=1e-8)
    for name, values in cols.items():
        np.testing.assert_allclose(back.columns[name], values, atol=1e-8)
    with pytest.raises(DataError, match="white space"):
        write_sto(tmp_path / "x.sto", t, {"a b": t}, "x", in_degrees=False)


def test_write_sto_loads_in_opensim(tmp_path):
    from fingerexo_cli.workflows.compare_opensim import import_opensim
    from fingerexo_cli.errors import SolverError

    try:
        opensim = import_opensim()          # also stops OpenSim writing an opensim.log in the current folder
    except SolverError as exc:  # not installed (optional extra fingerexo[opensim]) or broken
        pytest.skip(f"the optional 'opensim' package cannot be imported ({exc}); "
                    "install fingerexo[opensim] to check .sto files against OpenSim's own reader")
    t = np.linspace(0, 0.5, 11)
    path = write_sto(tmp_path / "controls.sto", t, {"TRIlong": 0.02 + t, "reserve_r_elbow_flex": -t}, "controls",
                     in_degrees=False)
    storage = opensim.Storage(str(path))
    assert storage.getSize() == 11
    labels = storage.getColumnLabels()
    assert [labels.get(i) for i in range(labels.getSize())] == ["time", "TRIlong", "reserve_r_elbow_flex"]
    assert storage.getLastTime() == pytest.approx(0.5)
    assert not storage.isInDegrees()


def test_run_with_sto_writes_states_controls_and_forces(tmp_path):
    import h5py

    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(CONFIGS / "healthy.yaml"), "--set", "trajectory.duration_s=0.1",
                                 "--out", str(out), "--sto"])
    assert result.exit_code == 0, result.output
    states, controls, forces = (read_storage(out / f) for f in ("states.sto", "controls.sto", "actuator_forces.sto"))
    with h5py.File(out / "series.h5") as f:
        q = f["q_rad"][()]
        excitation = f["excitation"][()]
        reserve = f["reserve_torque_Nm"][()]
        force = f["force_N"][()]
    # the states end at the trial's last time (0.1 s); controls and forces have one row per interval
    assert states.in_degrees and not controls.in_degrees and len(states.time) == 11 and len(controls.time) == 10
    assert states.time[-1] == pytest.approx(0.1) and controls.time[-1] == pytest.approx(0.09)
    for k, joint in enumerate(("mcp", "pip", "dip")):
        np.testing.assert_allclose(states.columns[joint][:-1], np.rad2deg(q[:, k]), atol=1e-6)
        assert f"{joint}_u" in states.columns
    assert "FDSI.activation" in states.columns
    np.testing.assert_allclose(controls.columns["FDSI"], excitation[:, 0], atol=1e-8)
    assert {"reserve_mcp", "reserve_pip", "reserve_dip"} <= set(controls.columns) & set(forces.columns)
    np.testing.assert_allclose(forces.columns["reserve_mcp"], reserve[:, 0], atol=1e-8)
    np.testing.assert_allclose(forces.columns["TE"], force[:, 6], atol=1e-6)


def test_compare_opensim_without_opensim_exits_2_with_one_line(tmp_path, monkeypatch):
    setup = tmp_path / "setup.xml"
    (tmp_path / "tasks.xml").write_text("<OpenSimDocument><CMC_TaskSet><objects><CMC_Joint name='mcp'>"
                                        "<coordinate>mcp</coordinate><kp>100</kp><kv>20</kv><weight>1</weight>"
                                        "</CMC_Joint></objects></CMC_TaskSet></OpenSimDocument>")
    setup.write_text("<OpenSimDocument><CMCTool name='t'><model_file>m.osim</model_file>"
                     "<desired_kinematics_file>m.mot</desired_kinematics_file><task_set_file>tasks.xml</task_set_file>"
                     "<initial_time>0</initial_time><final_time>1</final_time></CMCTool></OpenSimDocument>")
    monkeypatch.setitem(sys.modules, "opensim", None)        # import opensim -> ImportError
    result = runner.invoke(app, ["compare-opensim", str(CONFIGS / "healthy.yaml"), "--opensim-setup", str(setup),
                                 "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and "opensim" in lines[0] and "pip install" in lines[0], result.output
    assert not (tmp_path / "out").exists()
