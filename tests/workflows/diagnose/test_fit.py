"""The fit stage (workflows/diagnose/fit.py): a one-parameter effect's fit starts from the best of the
screening's value and values across the parameter's range, because the re-simulated residual need not be
convex in it. On the default finger a tendon friction at TFP (mu = 0.3) replayed open-loop with mu far
too small leaves the finger on another posture island: the residual is flat from 0 to ~0.1, and a local
fit from the library's typical value (0.1) stays there."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.evaluate import Evaluator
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


def test_a_one_parameter_fit_starts_in_the_basin_a_local_fit_from_the_typical_value_misses(friction_trials):
    model, exo, fit, held = friction_trials
    typical = EffectInstance("tendon_friction", "TFP", {"mu": 0.1})
    local, _ = refine_jointly(model, exo, [], [typical], fit, held, OUTPUTS, max_nfev=12)
    assert abs(local.new.parameters["mu"] - MU) > 0.1          # the local fit stays on the plateau
    ev = Evaluator(model, exo, fit, held, OUTPUTS)
    assert abs(scan_start(ev, [], typical).parameters["mu"] - MU) < 0.1
    scanned = refine(model, exo, [], typical, fit, held, OUTPUTS, evaluator=ev)
    assert scanned.new.parameters["mu"] == pytest.approx(MU, abs=0.01)
    assert np.sqrt(scanned.heldout_mse) < np.deg2rad(0.3) < np.sqrt(local.heldout_mse)


def test_effects_of_several_parameters_start_from_the_screening(friction_trials):
    model, exo, fit, held = friction_trials
    start = EffectInstance("joint_damping", "mcp", {"c_Nms": 1e-3, "exponent": 1.0})
    assert scan_start(Evaluator(model, exo, fit, held, OUTPUTS), [], start) is start
