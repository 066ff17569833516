"""Reference moment-arm CSVs: the shipped sets load; bad data is one DataError line naming file,
row/column and what is allowed; through the CLI it is exit code 2."""

import mujoco
import pytest
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.errors import DataError
from fingerexo_cli.workflows.fidelity.data import check_against_model, read_csv, split_curves_and_checks
from tests.conftest import CONFIGS, MODELS

runner = CliRunner()
DATA = CONFIGS.parent / "data" / "moment_arms"
HEADER = "muscle,joint,angle_deg,moment_arm_mm,source\n"


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))


def test_shipped_sets_load_as_curves_and_checks(model):
    myohand = read_csv(DATA / "myohand_index_model_derived.csv")
    ketchum = read_csv(DATA / "ketchum1978_index.csv")
    check_against_model(myohand + ketchum, model)
    curves, checks = split_curves_and_checks(myohand + ketchum)
    assert {("FDPI", "mcp"), ("FDPI", "pip"), ("FDPI", "dip"), ("FDSI", "mcp")} <= set(curves)
    assert curves[("FDPI", "mcp")].moment_arms_mm == (9.6, 10.5, 13.3, 14.4)   # sources §3.3
    assert sorted((c.muscle, c.joint, c.moment_arm_mm) for c in checks) == [   # sources §3.1
        ("FDPI", "dip", 6.5), ("FDPI", "mcp", 10.1), ("FDPI", "pip", 9.8), ("FDSI", "mcp", 12.1), ("FDSI", "pip", 8.3)]
    assert all(c.angle_deg is None for c in checks)


def test_scale_normalises_moment_arms():
    points = read_csv(DATA / "ketchum1978_index.csv", scale=0.5)
    assert points[0].moment_arm_mm == pytest.approx(3.25)


BAD = [
    # (file text, words the one-line message must contain)
    (HEADER + "FDPI,mcp,10,1e300,x\n", ["line 2", "'moment_arm_mm'", "not a finger tendon's moment arm"]),
    (HEADER + "FDPI,mcp,1000,9,x\n", ["line 2", "'angle_deg'", "outside [-180, 180]"]),
    ("", ["empty file", "muscle,joint,angle_deg,moment_arm_mm,source"]),
    (HEADER, ["no data rows"]),
    ("muscle,joint,angle,moment_arm_mm,source\nFDPI,mcp,0,9,x\n", ["missing column", "'angle_deg'", "required"]),
    ("muscle,joint,angle_deg,moment_arm_mm,source,weight\nFDPI,mcp,0,9,x,1\n", ["unknown column 'weight'", "allowed"]),
    (HEADER + "FDPI,mcp,abc,9,x\n", ["row 1 (line 2)", "column 'angle_deg'", "not a number", "'abc'"]),
    (HEADER + "FDPI,mcp,0,9,x\nFDPI,mcp,30,nine,x\n", ["row 2 (line 3)", "column 'moment_arm_mm'", "not a number"]),
    (HEADER + "FDPI,mcp,0,inf,x\n", ["column 'moment_arm_mm'", "finite"]),
    (HEADER + "FDPI,mcp,0,9\n", ["row 1", "expected 5 fields"]),
    (HEADER + "FDPI,mcp,0,,x\n", ["column 'moment_arm_mm'", "empty"]),
    (HEADER + "FDPI,mcp,,9,x\nFDPI,mcp,30,9,x\n", ["column 'angle_deg'", "blank", "single"]),
]
BAD_FOR_MODEL = [
    (HEADER + "FDPI,mcp,0,9,x\nFDXX,mcp,0,9,x\n", ["row 2", "column 'muscle'", "unknown muscle 'FDXX'", "FDSI, FDPI"]),
    (HEADER + "FDPI,wrist,0,9,x\n", ["row 1", "column 'joint'", "'wrist'", "allowed for FDPI: mcp, pip, dip"]),
    (HEADER + "FDSI,dip,0,5,x\n", ["column 'joint'", "FDSI does not span joint 'dip'", "mcp, pip"]),
    (HEADER + "FDPI,pip,150,9,x\n", ["column 'angle_deg'", "150 deg is outside", "0.0..120.0"]),
    (HEADER + "FDPI,mcp,-60,9,x\n", ["column 'angle_deg'", "-60 deg", "-50.0..90.0"]),
]


@pytest.mark.parametrize("text, words", BAD + BAD_FOR_MODEL)
def test_bad_data_is_one_line_naming_file_and_column(tmp_path, model, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DataError) as info:
        check_against_model(read_csv(path), model)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    for word in words:
        assert word in message, (word, message)


def _config(tmp_path, data_path, extra=""):
    config = tmp_path / "fit.yaml"
    config.write_text(f"model: {MODELS / 'finger_exo.xml'}\ndata: [{data_path}]\n"
                      f"muscles: {{FDPI: {{joints: [mcp]}}}}\n{extra}")
    return config


@pytest.mark.parametrize("text, words", [BAD[0], BAD[2], BAD[4], BAD_FOR_MODEL[0], BAD_FOR_MODEL[1], BAD_FOR_MODEL[3]])
def test_cli_bad_data_exits_2_with_one_line(tmp_path, text, words):
    data = tmp_path / "bad.csv"
    data.write_text(text)
    result = runner.invoke(app, ["fit-moment-arms", str(_config(tmp_path, data)), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(data) in lines[0], result.output
    for word in words:
        assert word in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("extra, words", [
    ("eps_points_mm: 2\n", ["unknown key 'eps_points_mm'"]),
    ("eps_radius_frac: 1.5\n", ["field 'eps_radius_frac'"]),
    ("target: spline\n", ["field 'target'"]),
])
def test_cli_bad_config_exits_2(tmp_path, extra, words):
    config = _config(tmp_path, DATA / "myohand_index_model_derived.csv", extra)
    result = runner.invoke(app, ["fit-moment-arms", str(config), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and str(config) in lines[0]
    for word in words:
        assert word in lines[0]


def test_cli_config_naming_what_the_model_or_data_lack_exits_2(tmp_path):
    ketchum_only = _config(tmp_path, DATA / "ketchum1978_index.csv")
    result = runner.invoke(app, ["fit-moment-arms", str(ketchum_only), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "no multi-angle data for FDPI at mcp" in result.output
    config = tmp_path / "fit2.yaml"
    config.write_text(f"model: {MODELS / 'finger_exo.xml'}\ndata: [{DATA / 'myohand_index_model_derived.csv'}]\n"
                      "muscles: {FDSI: {joints: [dip]}}\n")
    result = runner.invoke(app, ["fit-moment-arms", str(config), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "muscles.FDSI.joints" in result.output and "allowed: mcp, pip" in result.output


def test_a_csv_that_is_not_utf8_is_one_line(tmp_path):
    """A spreadsheet's Latin-1 export ('é' as byte 0xe9): a DataError naming the file and the byte, not a
    UnicodeDecodeError."""
    path = tmp_path / "latin1.csv"
    path.write_bytes((HEADER + "FDPI,mcp,0,9,Ketchum é\n").encode("latin-1"))
    with pytest.raises(DataError) as info:
        read_csv(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and "not UTF-8" in message and "0xe9" in message
