"""``build_model``'s compiled-model cache: the structure compiled once per process, what a case varies
(spring stiffness, muscle force and optimal length, joint stiffness and damping) set on a copy; the same
model, array for array, as compiling the edits in; the cached model never changed by a case."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from fingerexo_cli.batch.plan import load_trial
from fingerexo_cli.model import build
from tests.conftest import CONFIGS

EDITS = ["k3=600", "k1=900", "muscles.FDSI.f0_scale=0.5", "muscles.FDPI.l_opt_scale=0.9",
         "joints.pip.stiffness_scale=2", "joints.dip.damping_scale=3"]
ARRAYS = ("tendon_stiffness", "actuator_gainprm", "actuator_biasprm", "actuator_lengthrange", "jnt_stiffness",
          "dof_damping", "dof_armature", "body_mass", "site_pos", "tendon_lengthspring", "actuator_acc0",
          "dof_invweight0", "tendon_invweight0", "opt.timestep")


def _array(model, name):
    obj = model
    for part in name.split("."):
        obj = getattr(obj, part)
    return np.asarray(obj)


def test_edits_set_on_a_copy_give_the_model_compiled_with_them(monkeypatch):
    trial = load_trial(CONFIGS / "healthy.yaml", EDITS)
    build._COMPILED.clear()
    cached = build.build_model(trial).model
    monkeypatch.setattr(build, "_edits_apply_after_compile", lambda *args: False)
    compiled = build.build_model(trial).model
    for name in ARRAYS:
        assert np.array_equal(_array(cached, name), _array(compiled, name)), name


def test_one_compile_serves_every_case_and_none_changes_it():
    build._COMPILED.clear()
    first = build.build_model(load_trial(CONFIGS / "healthy.yaml", EDITS)).model
    assert len(build._COMPILED) == 1
    plain = build.build_model(load_trial(CONFIGS / "healthy.yaml")).model
    assert len(build._COMPILED) == 1                       # the same structure: no second compile
    k3 = plain.tendon("k3").id
    assert first.tendon_stiffness[k3] == 600 and plain.tendon_stiffness[k3] == 550
    fdsi = plain.actuator("FDSI").id
    assert first.actuator_gainprm[fdsi, 2] == pytest.approx(0.5 * plain.actuator_gainprm[fdsi, 2], rel=1e-15)
    build.build_model(load_trial(CONFIGS / "healthy.yaml", ["misalignment_mm=7"]))
    assert len(build._COMPILED) == 2                       # a change of structure compiles


def test_a_model_whose_length_ranges_the_compiler_computes_compiles_its_edits_in(tmp_path):
    text = (CONFIGS.parent / "models" / "finger_exo.xml").read_text()
    stripped = re.sub(r' lengthrange="[^"]*"', "", text, count=1)
    path = tmp_path / "no_range.xml"
    path.write_text(stripped)
    assert not build._edits_apply_after_compile(mujoco.MjSpec.from_file(str(path)), {"k1": 1.0}, {}, {})
