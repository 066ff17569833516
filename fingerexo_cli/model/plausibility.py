"""Is the model a plausible finger? Holds on the model alone (raw MuJoCo, no controller).

A hold starts from the straight finger, palm down (the models' gravity), sets some controls and keeps
them for ``seconds``; it reports where each finger joint ends and how far past its anatomical range it
went, over the whole hold (the transient of an abrupt start) and over its last ``settled_s`` (the
posture it holds). The holds the model is checked with:

* ``relaxed``: every control 0. On the finger alone that is the relaxed finger; with the device donned
  it is the device at zero command, its cables at their passive tension (pretension) only.
* ``flexors``, ``extensors``, ``all``: the finger's muscles at full excitation, which drive the joints
  into their range stops: the stops must hold there (a range end is a stiff passive moment of capsule
  and ligaments, OpenSim's CoordinateLimitForce; sources, "Plausibility references").

:func:`plausibility_metrics` turns the relaxed holds into metrics (a trial with ``plausibility: true``
reports them, so a calibration can hold them to physiological bounds): a relaxed finger rests flexed at
every joint, inside its range (Lee & Jung 2014, Int J Occup Saf Ergon 20:91: PIP the most flexed; the
MCP passive equilibrium of young adults 16-44 deg), and donning the device at zero command must not push
a joint past its range.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import mujoco
import numpy as np

from fingerexo_cli.model import anatomy
from fingerexo_cli.model.build import DESIGN_TEXT
from fingerexo_cli.model.generate import finger_model_text
from fingerexo_cli.names import FINGER_JOINTS

FLEXORS = ("FDSI", "FDPI")
EXTENSORS = ("EDCI", "EIP")
HOLDS: dict[str, tuple[str, ...]] = {"relaxed": (), "flexors": FLEXORS, "extensors": EXTENSORS,
                                     "all": FLEXORS + EXTENSORS}


@dataclass(frozen=True)
class Hold:
    """One hold's outcome, per finger joint (``FINGER_JOINTS`` order), deg."""

    final_deg: np.ndarray
    past_range_deg: np.ndarray          # farthest past the range over the whole hold (>= 0)
    settled_past_range_deg: np.ndarray  # ... over its last settled_s

    def as_dict(self) -> dict[str, float]:
        out = {}
        for j, final, past, settled in zip(FINGER_JOINTS, self.final_deg, self.past_range_deg,
                                           self.settled_past_range_deg):
            out.update({f"final_deg_{j}": float(final), f"past_range_deg_{j}": float(past),
                        f"settled_past_range_deg_{j}": float(settled)})
        return out


def hold(model: mujoco.MjModel, controls: dict[str, float], seconds: float = 3.0, settled_s: float = 1.0) -> Hold:
    """Hold ``controls`` (actuator name -> control; every other control 0) from the straight finger."""
    data = mujoco.MjData(model)
    for name, value in controls.items():
        data.ctrl[model.actuator(name).id] = value
    ids = [model.joint(j).id for j in FINGER_JOINTS]
    adr = model.jnt_qposadr[ids]
    lo, hi = model.jnt_range[ids].T
    worst, settled = np.zeros(len(ids)), np.zeros(len(ids))
    n = int(round(seconds / model.opt.timestep))
    n_settled = int(round(settled_s / model.opt.timestep))
    for k in range(n):
        mujoco.mj_step(model, data)
        q = data.qpos[adr]
        past = np.maximum(lo - q, q - hi)
        np.maximum(worst, past, out=worst)
        if k >= n - n_settled:
            np.maximum(settled, past, out=settled)
    return Hold(final_deg=np.rad2deg(data.qpos[adr]), past_range_deg=np.rad2deg(worst),
                settled_past_range_deg=np.rad2deg(settled))


def standard_holds(model: mujoco.MjModel, seconds: float = 3.0) -> dict[str, Hold]:
    """Every hold of ``HOLDS`` whose muscles the model has (the relaxed one always)."""
    names = {model.actuator(i).name for i in range(model.nu)}
    return {name: hold(model, {m: 1.0 for m in muscles}, seconds) for name, muscles in HOLDS.items()
            if set(muscles) <= names}


def compiled_design(model: mujoco.MjModel) -> dict | None:
    """The design table of a model ``fingerexo build-models`` wrote (its ``fingerexo_design`` custom
    text), read from the compiled model; None for any other model."""
    for i in range(model.ntext):
        if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i) == DESIGN_TEXT:
            start, size = int(model.text_adr[i]), int(model.text_size[i])
            return json.loads(bytes(model.text_data[start:start + size]).rstrip(b"\0").decode())
    return None


def plausibility_metrics(model: mujoco.MjModel) -> dict[str, float]:
    """Where the model rests with every control at 0 (``rest_*``: with a device donned, the device at zero
    command) and, for a generated model, where the finger alone of its design rests relaxed
    (``relaxed_finger_*``): each joint's angle (deg), the least flexed joint's, and the farthest past
    its range over the settled second."""
    out: dict[str, float] = {}
    rest = hold(model, {})
    out.update(_rest_metrics("rest", rest))
    recorded = compiled_design(model)
    if recorded is not None:
        design = anatomy.Design(**recorded)
        finger = mujoco.MjModel.from_xml_string(finger_model_text(design))
        out.update(_rest_metrics("relaxed_finger", hold(finger, {})))
    return out


def _rest_metrics(prefix: str, h: Hold) -> dict[str, float]:
    out = {f"{prefix}_deg_{j}": float(v) for j, v in zip(FINGER_JOINTS, h.final_deg)}
    out[f"{prefix}_min_flexion_deg"] = float(np.min(h.final_deg))
    out[f"{prefix}_past_range_deg"] = float(np.max(h.settled_past_range_deg))
    return out
