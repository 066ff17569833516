"""The shipped models' holds (raw MuJoCo, no CMC): the finger's range ends hold. A joint pushed against
its stop by the device's pretension or by every muscle at full excitation stays within a few degrees
of its anatomical range."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fingerexo_cli.model.plausibility import FLEXORS, standard_holds
from fingerexo_cli.names import FINGER_JOINTS
from tests.conftest import MODELS

SHIPPED = ("finger.xml", "finger_exo.xml", "finger_exo_rocking.xml")


def _holds(path):
    return standard_holds(mujoco.MjModel.from_xml_path(str(MODELS / path)))


@pytest.fixture(scope="module", params=SHIPPED)
def holds(request):
    return request.param, _holds(request.param)


def test_relaxed_finger_rests_inside_its_range(holds):
    """No activation (the device, where donned, at zero command): no joint past its range by more than 2 deg
    at any moment of the hold (measured 0.4-0.8 deg while the finger settles from the straight start)."""
    _, h = holds
    assert h["relaxed"].settled_past_range_deg.max() <= 2.0, h["relaxed"]
    assert h["relaxed"].past_range_deg.max() <= 2.0, h["relaxed"]


@pytest.mark.parametrize("group", ["flexors", "extensors", "all"])
def test_full_excitation_is_held_at_the_stops(holds, group):
    """Muscles stepped to full excitation at t = 0 slam the joints into their stops: the stops hold the
    posture within 2 deg of the range, and the abrupt step (no trial is this abrupt) overshoots by under
    8 deg while the joints arrive (measured 2-6 deg, ``benchmarks/bench_limits.py``). The flexors do reach
    the flexion stops (the test is not vacuous)."""
    path, h = holds
    assert h[group].settled_past_range_deg.max() <= 2.0, h[group]
    assert h[group].past_range_deg.max() <= 8.0, h[group]
    if group == "flexors" and path in ("finger.xml", "finger_exo.xml"):
        # the default models: the flexors' step passes a stop by no more than 5 deg at any moment
        # (measured 4.6 and 4.4 deg; the rocking model's lighter links 5.5 deg, within the 8 above)
        assert h[group].past_range_deg.max() <= 5.0, h[group]
    if group == "flexors":
        model = mujoco.MjModel.from_xml_path(str(MODELS / path))
        upper = np.rad2deg([model.jnt_range[model.joint(j).id][1] for j in FINGER_JOINTS])
        assert np.all(h[group].final_deg > upper - 2.0), h[group]


def test_the_old_soft_stops_gave_way():
    """The same flexor hold with MuJoCo's default limit softness (tc 0.02 s, impedance <= 0.95) and no
    armature holds a joint far past its range: the sizing is what makes the stops hold."""
    from fingerexo_cli.model.plausibility import hold

    model = mujoco.MjModel.from_xml_path(str(MODELS / "finger_exo.xml"))
    ids = [model.joint(j).id for j in FINGER_JOINTS]
    model.jnt_solref[ids] = (0.02, 1.0)
    model.jnt_solimp[ids] = (0.9, 0.95, 0.001, 0.5, 2.0)
    model.dof_armature[model.jnt_dofadr[ids]] = 0.0
    assert hold(model, {m: 1.0 for m in FLEXORS}).settled_past_range_deg.max() > 5.0
