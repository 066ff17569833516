"""Held-out trials that do not exercise the gap: a muscle's passive force on a held-out path that keeps the
muscle slack shows nothing there, while the fitting trials, which stretch it, miss by degrees. The
diagnosis is then judged on the fitting trials (by BIC, as without held-out trials) rather than called
``none``: a gap the data show is never 'nothing to explain'."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.evaluate import residuals_and_rms
from fingerexo_cli.workflows.diagnose.identify import diagnose
from fingerexo_cli.workflows.diagnose.matrix import verdict
from fingerexo_cli.workflows.diagnose.run import exotendons_of
from fingerexo_cli.workflows.diagnose.selection import EXPLAINED_FACTOR, heldout_unexercised
from fingerexo_cli.workflows.diagnose.synth import synthesize

ROOT = Path(__file__).resolve().parents[3]
NOISE_DEG = 0.2


def test_heldout_trials_judge_unless_they_show_nothing_the_fitting_trials_show():
    sigma = 0.01
    floor = EXPLAINED_FACTOR * sigma
    assert heldout_unexercised({"mcp": 5 * floor}, {"mcp": 0.9 * floor}, sigma)
    assert not heldout_unexercised({"mcp": 5 * floor}, {"mcp": 1.1 * floor}, sigma)      # they show it too
    assert not heldout_unexercised({"mcp": 0.9 * floor}, {"mcp": 0.9 * floor}, sigma)    # nothing anywhere
    assert not heldout_unexercised({"mcp": 5 * floor}, {}, sigma)                         # no held-out trial


@pytest.fixture(scope="module")
def slack_heldout():
    """FDPI's passive force x4 hidden on the default finger; 4 s pose-path inputs (the held-out path,
    seed 19, keeps FDPI slack; those of seeds 17 and 21 stretch it)."""
    model = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "finger_exo.xml"))
    exo = exotendons_of(model)
    hidden = [EffectInstance("passive_muscle_scale", "FDPI", {"scale": 4.0})]
    kw = dict(noise_deg=NOISE_DEG, input_design="poses", settle_s=1.0, effects=hidden)
    fit = [synthesize(model, exo, 4.0, seed=s, **kw) for s in (17, 21)]
    held = [synthesize(model, exo, 4.0, seed=19, **kw)]
    return model, exo, fit, held


def test_a_gap_only_the_fitting_trials_show_is_diagnosed_on_them_not_called_none(slack_heldout):
    model, exo, fit, held = slack_heldout
    outputs = ["mcp", "pip", "dip"]
    floor = EXPLAINED_FACTOR * np.deg2rad(NOISE_DEG)
    assert max(residuals_and_rms(model, exo, [], held, outputs)[1].values()) < floor     # the held-out: noise
    assert max(residuals_and_rms(model, exo, [], fit, outputs)[1].values()) > 5 * floor  # the fitting: degrees
    d = diagnose(model, exo, fit, held, workers=1, effects=["passive_muscle_scale"], n_refine=1, max_effects=1)
    assert d.heldout_unexercised
    assert [(e.name, e.location) for e in d.effects] == [("passive_muscle_scale", "FDPI")]
    assert d.effects[0].parameters["scale"] == pytest.approx(4.0, rel=0.05)
    assert max(d.judged_rms_after.values()) < floor < max(d.judged_rms_before.values())
    assert verdict(d) == "explained"
