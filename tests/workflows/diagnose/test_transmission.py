"""A rig with a load cell at the finger's end of a cable: the measured-trial column ``force_finger_<EXO>``,
the transmission identified from both tensions, and the angle-based diagnosis driven by the delivered
tension (so a friction in the sheath is not mistaken for something at the finger)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from fingerexo_cli.cli import app
from fingerexo_cli.io.measured import read_measured, write_measured
from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.workflows.diagnose.transmission import delivered, fit_transmission
from fingerexo_cli.workflows.diagnose.matrix import rig_model

EXO = ["TFD", "TFP", "TE"]
CAPSTAN = [EffectInstance("tendon_friction_capstan", "TFP", {"mu_wrap": 0.6})]


@pytest.fixture(scope="module")
def model():
    return rig_model()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """The rig model as a file, for the command."""
    from fingerexo_cli.model import anatomy
    from fingerexo_cli.model.generate import exo_model_text

    path = tmp_path_factory.mktemp("rig") / "rig.xml"
    path.write_text(exo_model_text(anatomy.Design(topology="rocking")))
    return path


def test_the_transmission_forms_known_answers():
    t, v = np.array([10.0, 10.0]), np.array([-0.01, 0.01])       # reeled in, drawn out
    np.testing.assert_allclose(delivered("tendon_friction_capstan", 0.5, t, v), 10 * np.exp([-0.5, 0.5]))
    np.testing.assert_allclose(delivered("tendon_friction", 0.2, t, v), [8.0, 12.0])
    np.testing.assert_allclose(delivered("cable_slack", 3.0, t, v), [7.0, 7.0])
    np.testing.assert_allclose(delivered("none", 0.0, t, v), t)


def test_the_load_cell_column_round_trips_and_is_validated(model, rig, tmp_path):
    trial = synthesize(model, EXO, 1.5, noise_deg=0.2, seed=1, effects=CAPSTAN, load_cell_noise_N=0.01)
    path = write_measured(tmp_path / "m.csv", trial)
    back = read_measured(path, model, EXO)
    np.testing.assert_allclose(back.finger_tension_N["TFP"], trial.finger_tension_N["TFP"], rtol=1e-8)
    frame = trial.to_frame()
    frame.loc[3, "force_finger_TE"] = -1.0
    frame.to_csv(tmp_path / "bad.csv", index=False)
    result = CliRunner().invoke(app, ["diagnose", "--model", str(rig), "--measured", str(tmp_path / "bad.csv"),
                                      "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "column 'force_finger_TE', row 4: negative tension" in result.output


def test_the_capstan_friction_is_named_from_the_two_tensions(model):
    trials = [synthesize(model, EXO, 4.0, noise_deg=0.2, seed=s, effects=CAPSTAN, load_cell_noise_N=0.01)
              for s in (11, 12)]
    found = {t["exotendon"]: t for t in fit_transmission(model, EXO, trials)}
    assert set(found) == set(EXO)
    assert found["TFP"]["named"]["name"] == "tendon_friction_capstan"
    assert found["TFP"]["named"]["parameters"]["mu_wrap"] == pytest.approx(0.6, rel=0.1)
    first, second = found["TFP"]["forms"][:2]                                   # ranked by BIC
    assert first["form"] == "tendon_friction_capstan" and second["form"] == "tendon_friction"
    assert second["bic"] - first["bic"] > 10 * np.log(found["TFP"]["samples_sliding"])   # the linear form fits worse
    assert found["TFD"]["named"] is None and found["TE"]["named"] is None       # no loss there


def test_with_load_cells_the_angles_show_no_effect_and_the_report_names_the_transmission(model, rig, tmp_path):
    files = []
    for seed in (11, 12, 13):
        trial = synthesize(model, EXO, 2.0, noise_deg=0.2, seed=seed, effects=CAPSTAN, load_cell_noise_N=0.002)
        files.append(write_measured(tmp_path / f"t{seed}.csv", trial))
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["diagnose", "--model", str(rig), "--measured", str(files[0]), "--measured",
                                      str(files[1]), "--holdout", str(files[2]), "--out", str(out), "--workers", "2"])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "report.json").read_text())
    assert report["effect"] == [] and report["verdict"] == "none", (report["verdict_reason"], report["noise_sd_rad"], report["gap_per_channel_before"])
    named = {t["exotendon"]: t["named"] for t in report["transmission"]}
    assert named["TFP"]["name"] == "tendon_friction_capstan" and named["TFD"] is None
