"""Residual evaluations in a pool's workers: the same fits as here, one evaluation at a time."""

import numpy as np
import pytest

from fingerexo_cli.batch.executors import JobPool
from fingerexo_cli.model.effects import EffectInstance
from fingerexo_cli.workflows.diagnose.evaluate import Evaluator, fitting_residuals, residuals_and_rms
from fingerexo_cli.workflows.diagnose.fit import refine, refine_jointly
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.workflows.diagnose.matrix import rig_model

EXO = ["TFD", "TFP", "TE"]
OUTPUTS = ["mcp", "pip", "dip"]
HIDDEN = [EffectInstance("joint_damping", "mcp", {"c_Nms": 3e-3, "exponent": 0.7}),
          EffectInstance("segment_mass", "midph", {"scale": 3.0})]


@pytest.fixture(scope="module")
def trials():
    model = rig_model()
    fit = [synthesize(model, EXO, 2.0, noise_deg=0.2, seed=s, effects=HIDDEN, outputs=OUTPUTS) for s in (11, 12)]
    held = [synthesize(model, EXO, 2.0, noise_deg=0.2, seed=13, effects=HIDDEN, outputs=OUTPUTS)]
    return model, fit, held


def test_a_joint_fit_is_the_same_with_its_evaluations_in_a_pool(trials):
    """Three parameters fitted together, the Jacobian's columns side by side in two workers: the
    parameters, the SSE, the SDs and the held-out errors equal the serial fit's to the last bit."""
    model, fit, held = trials
    starts = [EffectInstance("joint_damping", "mcp", {"c_Nms": 1e-3, "exponent": 1.0}),
              EffectInstance("segment_mass", "midph", {"scale": 1.5})]
    serial, serial_sd = refine_jointly(model, EXO, [], starts, fit, held, OUTPUTS, max_nfev=4)
    with JobPool(2, max_jobs=4) as pool:
        ev = Evaluator(model, EXO, fit, held, OUTPUTS, pool)
        assert ev.pooled
        pooled, pooled_sd = refine_jointly(model, EXO, [], starts, fit, held, OUTPUTS, max_nfev=4, evaluator=ev)
    assert [e.parameters for e in pooled.effects] == [e.parameters for e in serial.effects]
    assert pooled.sse_fit == serial.sse_fit and pooled_sd == serial_sd
    np.testing.assert_array_equal(pooled.heldout_r, serial.heldout_r)
    assert pooled.heldout_rms == serial.heldout_rms
    start_r = fitting_residuals(model, EXO, starts, fit, OUTPUTS)
    assert pooled.sse_fit < start_r @ start_r


def test_fits_mapped_in_threads_come_back_in_job_order(trials):
    model, fit, held = trials
    starts = [EffectInstance("segment_mass", "midph", {"scale": 1.2}), EffectInstance("joint_offset", "pip", {}),
              EffectInstance("segment_mass", "proxph", {"scale": 1.2})]
    jobs = [(model, EXO, [], s, fit, held, OUTPUTS, 3) for s in starts]
    with JobPool(2, max_jobs=4) as pool:
        mapped = Evaluator(model, EXO, fit, held, OUTPUTS, pool).map(refine, jobs)
    assert [(c.new.name, c.new.location) for c in mapped] == [(s.name, s.location) for s in starts]
    assert [c.sse_fit for c in mapped] == [refine(*job).sse_fit for job in jobs]


def test_the_per_channel_rms_is_that_of_the_residuals(trials):
    model, _, held = trials
    r, rms = residuals_and_rms(model, EXO, [], held, OUTPUTS)
    per_channel = r.reshape(len(OUTPUTS), -1)
    assert list(rms) == OUTPUTS
    np.testing.assert_allclose([rms[j] for j in OUTPUTS], np.sqrt(np.mean(per_channel**2, axis=1)), rtol=1e-12)
    assert max(rms.values()) > np.deg2rad(0.4)     # what the nominal model lacks shows above the 0.2 deg noise
