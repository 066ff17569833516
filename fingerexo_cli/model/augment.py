"""The augmented model: the nominal MJCF with the named effects added.

MJCF-expressible effects are written as MJCF attributes (joint damping, frictionloss, armature,
springref, stiffness; body mass and inertia; muscle passive force scale). The others (nonlinear joint
moments, power-law damping, exotendon friction and slack, sensor offsets) are listed, as JSON, in the
MJCF's custom text ``fingerexo_effects``: any MuJoCo user loads the file, and fingerexo (``run``,
``sweep``, ``diagnose``) also applies the listed effects (:class:`PassiveEffects`). A YAML file beside
it lists every added effect for people.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import mujoco
import numpy as np
import yaml

from fingerexo_cli.io.store import write_text
from fingerexo_cli.model.effects import LIBRARY, EffectInstance, Plan, make_plan
from fingerexo_cli.model.index import named

TEXT_NAME = "fingerexo_effects"


def _non_mjcf(effects: list[EffectInstance]) -> list[EffectInstance]:
    out = []
    for inst in effects:
        effect = inst.effect
        p = effect.defaults() | inst.parameters
        native = effect.mjcf or (inst.name == "joint_damping" and abs(p["exponent"] - 1.0) < 1e-9)
        if not native:
            out.append(inst)
    return out


def write_augmented(nominal_path: Path, model: mujoco.MjModel, exotendons: list[str],
                    effects: list[EffectInstance], out_dir: Path) -> tuple[Path, Path]:
    """Write ``out_dir/model_augmented.xml`` and ``model_augmented.yaml``; returns both paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    spec = mujoco.MjSpec.from_file(str(nominal_path))
    spec.modelname = f"{spec.modelname}_augmented"
    plan = make_plan(model, exotendons, effects)
    aug = plan.model
    for j in range(model.njnt):
        joint = spec.joint(model.joint(j).name)
        dof, qadr = model.jnt_dofadr[j], model.jnt_qposadr[j]
        damping = np.array(joint.damping)
        damping[0] = aug.dof_damping[dof]
        joint.damping = damping
        stiffness = np.array(joint.stiffness)
        stiffness[0] = aug.jnt_stiffness[j]
        joint.stiffness = stiffness
        joint.frictionloss = float(aug.dof_frictionloss[dof])
        joint.armature = float(aug.dof_armature[dof])
        joint.springref = float(aug.qpos_spring[qadr])
    for b in range(1, model.nbody):
        if aug.body_mass[b] != model.body_mass[b]:
            body = spec.body(model.body(b).name)
            scale = aug.body_mass[b] / model.body_mass[b]
            body.mass = float(aug.body_mass[b])
            body.fullinertia = np.array(body.fullinertia) * scale
        if not np.array_equal(aug.body_ipos[b], model.body_ipos[b]):       # a moved centre of mass
            body = spec.body(model.body(b).name)
            body.ipos = np.array(body.ipos) + (aug.body_ipos[b] - model.body_ipos[b])
    for a in range(model.nu):
        if not np.array_equal(aug.actuator_biasprm[a], model.actuator_biasprm[a]):
            actuator = spec.actuator(model.actuator(a).name)
            bias = np.array(actuator.biasprm)
            bias[: len(aug.actuator_biasprm[a])] = aug.actuator_biasprm[a]
            actuator.biasprm = bias
    listed = _non_mjcf(effects)
    if listed:
        spec.add_text(name=TEXT_NAME, data=json.dumps({"exotendons": exotendons,
                                                       "effects": [e.as_dict() for e in listed]}))
    xml_path = out_dir / "model_augmented.xml"
    write_text(xml_path, spec.to_xml())
    yaml_path = out_dir / "model_augmented.yaml"
    write_text(yaml_path, yaml.safe_dump({
        "mjcf": xml_path.name, "nominal": str(nominal_path),
        "effects": [e.as_dict() | {"in": "custom text fingerexo_effects" if e in listed else "MJCF attributes"}
                    for e in effects]}, sort_keys=False))
    return xml_path, yaml_path


def listed_effects(model: mujoco.MjModel) -> tuple[list[str], list[EffectInstance]]:
    """The effects an augmented MJCF lists in its custom text (none for an ordinary model)."""
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, TEXT_NAME)
    if i < 0:
        return [], []
    raw = bytes(model.text_data[model.text_adr[i]: model.text_adr[i] + model.text_size[i] - 1]).decode()
    data = json.loads(raw)
    return data["exotendons"], [EffectInstance(e["name"], e["location"], e["parameters"]) for e in data["effects"]]


class PassiveEffects:
    """Applies an augmented model's listed (non-MJCF) effects inside MuJoCo's own step, through the
    passive-force callback ``mjcb_passive`` (so the CMC's linearisation sees them too). The exotendon
    tension is the actuator force of the previous evaluation. Sensor offsets do not act on the physics.

        with PassiveEffects(model):
            mujoco.mj_step(model, data)
    """

    def __init__(self, model: mujoco.MjModel):
        exotendons, effects = listed_effects(model)
        self.active = bool(effects)
        if not self.active:
            return
        plan: Plan = make_plan(copy.copy(model), exotendons, effects)   # only the per-step parts are used
        self.model = model
        dof, _, c, n = plan.power_damping_arrays()
        self.pd = (dof, c, n)
        self.stribeck_dofs = plan.stribeck_dofs
        self.exo_act = np.array([named(model).actuator(e) for e in exotendons], dtype=int)
        self.exo_tendon = model.actuator_trnid[self.exo_act, 0]
        self.plan, self.cables = plan, plan.cables
        self.jac = np.zeros((model.ntendon, model.nv))

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if m is not self.model and m.nv != self.model.nv:
            return
        plan, cables = self.plan, self.cables
        if plan.has_passive_moments:
            plan.add_passive_moments(d.qpos, d.qfrc_passive)
        if self.stribeck_dofs.size:
            m.dof_frictionloss[self.stribeck_dofs] = plan.stribeck_frictionloss(d.qvel[self.stribeck_dofs])
        pdof, c, n = self.pd
        if pdof.size:
            v = d.qvel[pdof]
            d.qfrc_passive[pdof] -= c * np.sign(v) * np.abs(v) ** n
        if cables.rub or cables.slack:
            tension = np.maximum(-d.actuator_force[self.exo_act], 0.0)
            m.tendon_frictionloss[self.exo_tendon] = cables.friction_N(tension, d.ten_velocity[self.exo_tendon])
            if cables.slack:
                mujoco.mju_sparse2dense(self.jac, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
                d.qfrc_passive += cables.lost_N(tension) @ self.jac[self.exo_tendon]

    def __enter__(self):
        if self.active:
            mujoco.set_mjcb_passive(self)
        return self

    def __exit__(self, *exc):
        if self.active:
            mujoco.set_mjcb_passive(None)
        return False


def effect_library_table() -> list[dict]:
    """Name, location kind, parameters (unit, bounds) and description of every effect."""
    return [{"name": e.name, "location": e.kind, "description": e.description,
             "parameters": {p.name: {"unit": p.unit, "bounds": [p.lo, p.hi]} for p in e.params}}
            for e in LIBRARY.values()]
