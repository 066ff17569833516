"""Identification on data the effect library did not make.

The "true" rig is the nominal rig's MJCF edited by hand through MjSpec (a joint's ``damping``, a joint's
``frictionloss``, a body's ``mass`` and inertia), compiled, and driven by the synthetic inputs with no
effect installed; ``diagnose`` then works on the nominal rig. A library effect whose installation were
wrong (say, Coulomb friction at half strength) would no longer fit these data, where it still would fit
data it generated itself.
"""

from __future__ import annotations

from typing import Callable

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model import anatomy
from fingerexo_cli.model.generate import exo_model_text
from fingerexo_cli.workflows.diagnose.identify import diagnose, residuals
from fingerexo_cli.workflows.diagnose.synth import synthesize
from fingerexo_cli.workflows.diagnose.matrix import FIT_SEEDS, GAP_SHRINK, HELDOUT_SEED

EXO = ["TFD", "TFP", "TE"]
DURATION_S = 4.0
NOISE_DEG = 0.2
PARAMETER_TOLERANCE = 0.2      # fitted value within 20 % of the edit


def rig_text() -> str:
    return exo_model_text(anatomy.Design(topology="rocking"))


def edited_rig(edit: Callable[[mujoco.MjSpec], None]) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_string(rig_text())
    edit(spec)
    return spec.compile()


def add_damping(spec: mujoco.MjSpec) -> None:
    spec.joint("mcp").damping = spec.joint("mcp").damping + np.array([3e-3, 0.0, 0.0])


def add_friction(spec: mujoco.MjSpec) -> None:
    spec.joint("dip").frictionloss = spec.joint("dip").frictionloss + 1.5e-3


def heavier_middle_phalanx(spec: mujoco.MjSpec) -> None:
    body = spec.body("midph")
    body.mass = 4.0 * body.mass
    body.fullinertia = 4.0 * np.asarray(body.fullinertia)


CASES = [
    ("joint_damping", "mcp", "c_Nms", 3e-3, add_damping),
    ("coulomb_friction", "dip", "f_Nm", 1.5e-3, add_friction),
    ("segment_mass", "midph", "scale", 4.0, heavier_middle_phalanx),
]


@pytest.fixture(scope="module")
def nominal() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(rig_text())


@pytest.mark.parametrize("name,location,parameter,value,edit", CASES, ids=[c[0] for c in CASES])
def test_names_an_effect_made_by_an_mjcf_edit(nominal, name, location, parameter, value, edit):
    truth_model = edited_rig(edit)
    fit = [synthesize(truth_model, EXO, DURATION_S, noise_deg=NOISE_DEG, seed=s) for s in FIT_SEEDS]
    held = [synthesize(truth_model, EXO, DURATION_S, noise_deg=NOISE_DEG, seed=HELDOUT_SEED)]
    truth = synthesize(truth_model, EXO, DURATION_S, seed=HELDOUT_SEED)
    d = diagnose(nominal, EXO, fit, held)
    named = [(e.name, e.location) for e in d.effects]
    assert named == [(name, location)], f"edited {name} at {location} in the MJCF; diagnose named {named}"
    fitted = d.effects[0].parameters[parameter]
    assert fitted == pytest.approx(value, rel=PARAMETER_TOLERANCE), f"{parameter}: edit {value:g}, fitted {fitted:g}"
    before = np.sqrt(np.mean(residuals(nominal, EXO, [], [truth], d.outputs) ** 2))
    after = np.sqrt(np.mean(residuals(nominal, EXO, d.effects, [truth], d.outputs) ** 2))
    assert 1.0 - after / before >= GAP_SHRINK, f"held-out gap {before:.4f} -> {after:.4f} rad"
