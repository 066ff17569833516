"""The fit stage (workflows/diagnose/fit.py) and its objective. On the default finger a tendon friction at
TFP (mu = 0.3) replayed open-loop over the whole trial with mu far too small leaves the finger on another
posture island: that residual is flat from 0 to ~0.1. The fit's objective restarts the replay from the
measured state every FIT_SEGMENT_S (multiple shooting): its residual falls steadily to the truth, and a
local fit from the library's typical value (0.1) reaches it. A one-parameter effect's fit also starts
from the best of the screening's value and values across the parameter's range."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.evaluate import FIT_STRIDE, Evaluator, fitting_residuals, residuals
from fingerexo_cli.workflows.diagnose.fit import refine, refine_jointly, scan_start
from fingerexo_cli.workflows.diagnose.run import exotendons_of
from fingerexo_cli.workflows.diagnose.synth import synthesize

ROOT = Path(__file__).resolve().parents[3]
OUTPUTS = ["mcp", "pip", "dip"]
MU = 0.3


@pytest.fixture(scope="module")
def friction_trials():
    model = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "finger_exo.xml"))
    exo = exotendons_of(model)
    kw = dict(noise_deg=0.2, input_design="poses", settle_s=1.0,
              effects=[EffectInstance("tendon_friction", "TFP", {"mu": MU})])
    return model, exo, [synthesize(model, exo, 10.0, seed=12, **kw)], [synthesize(model, exo, 10.0, seed=13, **kw)]


def _sse(r: np.ndarray) -> float:
    return float(r @ r)


def test_one_replay_of_the_trial_has_a_plateau_the_multiple_shooting_objective_has_not(friction_trials):
    model, exo, fit, _ = friction_trials
    mus = (0.0, 0.05, 0.1, 0.2, 0.3)
    at = [[EffectInstance("tendon_friction", "TFP", {"mu": mu})] for mu in mus]
    whole = [_sse(residuals(model, exo, e, fit, OUTPUTS, FIT_STRIDE)) for e in at]
    shot = [_sse(fitting_residuals(model, exo, e, fit, OUTPUTS)) for e in at]
    # one replay: mu 0 to 0.1 land on one posture island, as far from the data as each other
    assert max(whole[:3]) < 1.1 * min(whole[:3]) and min(whole[:3]) > 100 * whole[-1]
    # restarted every FIT_SEGMENT_S: each step towards the truth lowers the residual, least at the truth
    assert all(a > 1.3 * b for a, b in zip(shot, shot[1:]))
    assert shot[-1] < 2.0 * whole[-1]         # the restarts cost little at the truth (the noise)


def test_a_local_fit_from_the_typical_value_reaches_the_truth_and_the_scan_starts_there_too(friction_trials):
    model, exo, fit, held = friction_trials
    typical = EffectInstance("tendon_friction", "TFP", {"mu": 0.1})
    local, _ = refine_jointly(model, exo, [], [typical], fit, held, OUTPUTS, max_nfev=12)
    assert local.new.parameters["mu"] == pytest.approx(MU, abs=0.01)
    ev = Evaluator(model, exo, fit, held, OUTPUTS)
    assert abs(scan_start(ev, [], typical).parameters["mu"] - MU) < 0.1
    scanned = refine(model, exo, [], typical, fit, held, OUTPUTS, evaluator=ev)
    assert scanned.new.parameters["mu"] == pytest.approx(MU, abs=0.01)
    assert np.sqrt(scanned.heldout_mse) < np.deg2rad(0.3)


def test_effects_of_several_parameters_start_from_the_screening(friction_trials):
    model, exo, fit, held = friction_trials
    start = EffectInstance("joint_damping", "mcp", {"c_Nms": 1e-3, "exponent": 1.0})
    assert scan_start(Evaluator(model, exo, fit, held, OUTPUTS), [], start) is start
