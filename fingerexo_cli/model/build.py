"""The only place that compiles MJCF. Applies a trial's edits through ``mujoco.MjSpec`` and adds the
CMC's reserve actuators, then returns the compiled model with name -> index maps.

Edits (each a small function of the spec):
* ``k1``-``k4``: tendon ``stiffness`` (N/m);
* ``misalignment_mm``: moves every site that carries a dorsal unit vector in its ``user`` data by
  (new - model's ``misalignment_mm`` custom numeric) along that vector (both ends of each spring move
  together, so the springs' rest lengths are unchanged);
* muscle ``f0_scale``: gainprm[2] (force) x factor;
* muscle ``l_opt_scale`` (contracture): with ``lengthrange`` and the tendon slack length fixed,
  L0' = s L0 and range' = (lengthrange - l_slack) / L0', i.e. range' = r0_slack + (range - r0_slack)/s
  where l_slack = lengthrange0 - range0 L0 (MuJoCo's muscle length mapping);
* joint ``stiffness_scale`` / ``damping_scale``;
* reserves: one motor per joint with degrees of freedom to track, gear = ``reserve_torque_Nm``;
* residuals: six motors on every free joint (a floating root): forces along the world axes, gear
  ``residual_force_N``, and moments about the body's axes, gear ``residual_moment_Nm`` (MuJoCo's free
  joint dofs), as OpenSim's RRA/CMC give the pelvis; the CMC holds the root at its initial pose with
  them (:mod:`fingerexo_cli.sim.cmc.loop`).
"""

from __future__ import annotations

import copy
import functools
import json
from collections import OrderedDict
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.errors import ModelError, SpecError
from fingerexo_cli.io.model_files import model_files
from fingerexo_cli.io.opensim import motion_joints
from fingerexo_cli.model import anatomy
from fingerexo_cli.model.generate import exo_model_text
from fingerexo_cli.model.hosted import mounted_prefixes, mounted_roles, mounted_spec, translate_trial
from fingerexo_cli.model.index import named
from fingerexo_cli.names import SPRINGS

RESERVE_PREFIX = "reserve_"
RESIDUAL_PREFIX = "residual_"
RESIDUAL_AXES = ("FX", "FY", "FZ", "MX", "MY", "MZ")     # OpenSim's residual names (Delp et al. 2007)


@dataclass
class BuiltModel:
    model: mujoco.MjModel
    path: Path
    build_s: float
    joint_names: list[str]
    actuator_names: list[str]
    muscle_ids: np.ndarray          # actuators with activation dynamics that the QP treats as muscles
    exotendon_ids: np.ndarray       # subset of muscle_ids that belong to the device
    reserve_ids: np.ndarray
    reserve_joint: list[str]
    spring_tendon_ids: dict[str, int] = field(default_factory=dict)
    roles: dict | None = None           # a mounted model's finger names in the host's (model.hosted.mounted_roles)
    residual_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))   # 6 per free root
    residual_joint: list[str] = field(default_factory=list)       # the free joints, in residual order
    misalignment_mm: float | None = None
    trial: TrialSpec | None = None

    @property
    def torque_actuated(self) -> np.ndarray:
        """Per actuator: True where it acts on a joint (its output is a torque, N m), False where it pulls
        a tendon or acts at a site (a force, N)."""
        trntype = self.model.actuator_trntype
        return (trntype == int(mujoco.mjtTrn.mjTRN_JOINT)) | (trntype == int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))

    def output(self, actuator_force: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """What actuators ``ids`` deliver, from MuJoCo's scalar ``actuator_force`` (rows: samples): a
        tendon's tension, N (gear x pull, >= 0 while it pulls), or a joint actuator's torque, N m (gear x
        force, + in the joint's positive direction)."""
        gear = self.model.actuator_gear[ids, 0]
        sign = np.where(self.torque_actuated[ids], 1.0, -1.0)
        return actuator_force[..., ids] * (sign * gear)

    def joint_dof(self, name: str) -> int:
        return int(named(self.model).dof(name))

    def joint_qpos(self, name: str) -> int:
        return int(named(self.model).qpos(name))


def one_line(exc: Exception) -> str:
    """An exception's message folded onto one line (for the CLI's one-line errors)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def load_model(path: Path | str) -> mujoco.MjModel:
    """Compile an MJCF file as it is (no edits), or a mount file (the exoskeleton module on a host model,
    :mod:`fingerexo_cli.model.hosted`); missing or invalid files are a one-line ModelError."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: model file not found")
    if path.suffix in (".yaml", ".yml"):
        return mounted_spec(path).compile()
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:
        raise ModelError(f"{path}: cannot load MJCF: {one_line(exc)}") from None


def _named(items) -> dict[str, object]:
    return {item.name: item for item in items}


def _check_names(kind: str, field_name: str, names, available, source) -> None:
    for name in names:
        if name not in available:
            raise SpecError(f"{source}: field '{field_name}': unknown {kind} '{name}' "
                            f"(model has: {', '.join(sorted(available)) or 'none'})")


def _check_trajectory_names(trial: TrialSpec, joints: dict, source) -> None:
    """Every joint the reference moves, couples or holds is one of the model's, and a held joint is one
    angle (a hinge or a slide, not a ball or a free joint)."""
    trajectory = trial.trajectory
    _check_names("joint", "trajectory.joints", trajectory.joints, joints, source)
    _check_names("joint", "trajectory.coupled", trajectory.coupled, joints, source)
    _check_names("joint", "trajectory.held_deg", trajectory.held_deg, joints, source)
    one_angle = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
    for name in [*trajectory.joints, *trajectory.coupled, *trajectory.held_deg]:
        if joints[name].type not in one_angle:
            raise SpecError(f"{source}: field 'trajectory': joint '{name}' is a {joints[name].type.name[6:].lower()} "
                            "joint; only a hinge or a slide joint follows or holds one angle")


def _apply_misalignment(spec: mujoco.MjSpec, value_mm: float, source) -> float:
    try:
        current = float(spec.numeric("misalignment_mm").data[0])
    except Exception:
        raise SpecError(f"{source}: field 'misalignment_mm': the model has no 'misalignment_mm' custom numeric") from None
    delta_m = (value_mm - current) / 1000.0
    for site in spec.sites:
        direction = np.array(list(site.userdata)[:3]) if len(site.userdata) >= 3 else np.zeros(3)
        if np.any(direction):
            site.pos = np.array(site.pos) + delta_m * direction
    spec.numeric("misalignment_mm").data = [value_mm]
    return value_mm


DESIGN_TEXT = "fingerexo_design"


def model_design(spec: mujoco.MjSpec) -> dict | None:
    """The design table a generated model was written from (its ``fingerexo_design`` custom text)."""
    for text in spec.texts:
        if text.name == DESIGN_TEXT:
            return json.loads(text.data)
    return None


@functools.lru_cache(maxsize=16)
def _generated_text(design) -> str:

    return exo_model_text(design)


def _regenerate(spec: mujoco.MjSpec, values: dict[str, float], path: Path, source) -> mujoco.MjSpec:
    """The model regenerated from its own design table with ``values`` replaced (``trial.design``)."""

    recorded = model_design(spec)
    if recorded is None:
        raise SpecError(f"{source}: field 'design': {path} was not written by `fingerexo build-models` "
                        f"(no '{DESIGN_TEXT}' custom text), so it has no design table to change")
    for name, value in values.items():
        if name not in anatomy.DESIGN_BOUNDS:
            raise SpecError(f"{source}: field 'design.{name}': not a design value "
                            f"(allowed: {', '.join(sorted(anatomy.DESIGN_BOUNDS))})")
        lo, hi, why = anatomy.DESIGN_BOUNDS[name]
        if not lo <= value <= hi:
            raise SpecError(f"{source}: field 'design.{name}': {value:g} is outside [{lo:g}, {hi:g}] ({why})")
    design = anatomy.Design(**recorded).with_values(**values)
    return mujoco.MjSpec.from_string(_generated_text(design))


@functools.lru_cache(maxsize=8)
def _mounted(path: str, stamp: tuple) -> mujoco.MjSpec:
    return mounted_spec(path)


def _mounted_copy(path: Path) -> mujoco.MjSpec:
    """A mount file's spec, built once per process while its files are unchanged (the host's compile and
    the module's placement take ~0.6 s, a hand trial's CMC less), copied for the trial's edits."""
    return _mounted(str(Path(path).resolve()), file_stamps(path)).copy()


_FILES: dict[str, tuple[list[Path], tuple]] = {}


def file_stamps(path: Path) -> tuple:
    """(file, mtime, size) of every file of the model at ``path`` (:func:`model_files`). The list is read
    once per process and again only where one of its files changed (a new include changes the file that
    names it), so a sweep's cases do not parse the model's XML each."""
    key = str(Path(path).resolve())
    cached = _FILES.get(key)
    if cached is not None:
        try:
            stamp = tuple((str(f), st.st_mtime_ns, st.st_size) for f in cached[0] for st in (f.stat(),))
        except OSError:
            stamp = None
        if stamp == cached[1]:
            return stamp
    files = model_files(path)
    stamp = tuple((str(f), f.stat().st_mtime_ns, f.stat().st_size) for f in files)
    _FILES[key] = (files, stamp)
    return stamp


_COMPILED: "OrderedDict[tuple, mujoco.MjModel]" = OrderedDict()
_COMPILED_SIZE = 16


def _compile(spec: mujoco.MjSpec, path: Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:
        raise ModelError(f"{path}: does not compile: {str(exc).splitlines()[0]}") from None


def _structure_key(path: Path, trial: TrialSpec, misalignment, reserve_joint, residual_joint) -> tuple:
    """What decides a compiled model's structure: the model's files (and a design's regeneration), the
    hinge offset, the reserves and residuals this package adds, the time step. Spring stiffness, muscle
    and joint scales are not in it: they are set on a copy of the compiled model."""
    stamp = file_stamps(path)
    cmc = trial.cmc
    return (stamp, tuple(sorted(trial.design.items())), misalignment, tuple(reserve_joint), cmc.reserve_torque_Nm,
            cmc.reserve_limit, tuple(residual_joint), cmc.residual_force_N, cmc.residual_moment_Nm,
            cmc.residual_limit, cmc.timestep_s)


def _compiled(spec: mujoco.MjSpec, key: tuple, path: Path) -> mujoco.MjModel:
    """The compiled model of ``key``, compiled once per process (a worker's cases share it)."""
    if key in _COMPILED:
        _COMPILED.move_to_end(key)
        return _COMPILED[key]
    model = _COMPILED[key] = _compile(spec, path)
    while len(_COMPILED) > _COMPILED_SIZE:
        _COMPILED.popitem(last=False)
    return model


def _edits_apply_after_compile(spec: mujoco.MjSpec, springs: dict, muscles: dict, joints: dict) -> bool:
    """Whether the numeric edits give the same model set on the compiled one as compiled in: no muscle
    whose length range the compiler computes (it simulates the model, stiffness included), no edited
    joint or tendon with the higher terms of a polynomial spring or damper."""
    for actuator in spec.actuators:
        if actuator.gaintype == mujoco.mjtGain.mjGAIN_MUSCLE and not actuator.lengthrange[0] < actuator.lengthrange[1]:
            return False
    tendons, joints_by_name = _named(spec.tendons), _named(spec.joints)
    if any(np.any(np.array(tendons[n].stiffness)[1:]) for n in springs):
        return False
    return not any(np.any(np.array(joints_by_name[n].stiffness)[1:]) or np.any(np.array(joints_by_name[n].damping)[1:])
                   for n in joints)


def _scaled_optimal_range(gain, length_range, scale: float) -> tuple[float, float]:
    """The normalised length range (gainprm[0:2]) of a muscle whose optimal fibre length is scaled by
    ``scale`` with its tendon slack length fixed (MuJoCo's muscle: L0 = (lr1 - lr0) / (r1 - r0))."""
    r0, r1 = gain[0], gain[1]
    lr0, lr1 = length_range
    l0 = (lr1 - lr0) / (r1 - r0)
    l_slack = lr0 - r0 * l0
    new_l0 = scale * l0
    return (lr0 - l_slack) / new_l0, (lr1 - l_slack) / new_l0


def _apply_numeric_edits(model: mujoco.MjModel, springs: dict, muscles: dict, joints: dict) -> None:
    for name, stiffness in springs.items():
        model.tendon_stiffness[model.tendon(name).id] = stiffness
    for name, (f0_scale, l_opt_scale) in muscles.items():
        i = model.actuator(name).id
        muscle_bias = model.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_MUSCLE
        if f0_scale != 1.0:
            model.actuator_gainprm[i, 2] *= f0_scale
            if muscle_bias:
                model.actuator_biasprm[i, 2] *= f0_scale
        if l_opt_scale != 1.0:
            new_range = _scaled_optimal_range(model.actuator_gainprm[i], model.actuator_lengthrange[i], l_opt_scale)
            model.actuator_gainprm[i, 0:2] = new_range
            if muscle_bias:
                model.actuator_biasprm[i, 0:2] = new_range
    for name, (stiffness_scale, damping_scale) in joints.items():
        j = model.joint(name).id
        model.jnt_stiffness[j] *= stiffness_scale
        model.dof_damping[model.jnt_dofadr[j]] *= damping_scale


def _apply_numeric_edits_to_spec(spec: mujoco.MjSpec, springs: dict, muscles: dict, joints: dict) -> None:
    tendons, actuators, joints_by_name = _named(spec.tendons), _named(spec.actuators), _named(spec.joints)
    for name, value in springs.items():
        stiffness = np.array(tendons[name].stiffness)
        stiffness[0] = value
        tendons[name].stiffness = stiffness
    for name, (f0_scale, l_opt_scale) in muscles.items():
        actuator = actuators[name]
        gain, bias = np.array(actuator.gainprm), np.array(actuator.biasprm)
        muscle_bias = actuator.biastype == mujoco.mjtBias.mjBIAS_MUSCLE
        if f0_scale != 1.0:
            gain[2] *= f0_scale
            bias[2] *= f0_scale if muscle_bias else 1.0
        if l_opt_scale != 1.0:
            gain[0:2] = _scaled_optimal_range(gain, actuator.lengthrange, l_opt_scale)
            if muscle_bias:
                bias[0:2] = gain[0:2]
        actuator.gainprm, actuator.biasprm = gain, bias
    for name, (stiffness_scale, damping_scale) in joints.items():
        joint = joints_by_name[name]
        joint.stiffness = np.array(joint.stiffness) * stiffness_scale
        joint.damping = np.array(joint.damping) * damping_scale


DEFAULT_TRACKING_WEIGHT = 1000.0     # Eq. (3)'s finger-joint weight (Agarwal et al. 2016, §3.4)


@functools.cache
def _default_trial() -> TrialSpec:
    """The trial spec's defaults, built once (every build compares against them)."""
    return TrialSpec()


def resolve_model_defaults(trial: TrialSpec, joint_names, actuator_names=None) -> TrialSpec:
    """Fit the trial's default mappings to the model: drop the default tracking weights and held angles of
    joints the model does not have (the defaults name this package's finger and exoskeleton joints), also
    where a dotted override edited one entry of a default mapping (every default key still there); give
    every other joint the trajectory moves or holds the finger joints' weight (so any model's joints are
    tracked without a weights list; joints the trajectory does not name are free); keep of the default
    exotendons those the model has (``actuator_names``; none: a model without the device). A mapping the
    user wrote is kept as written, and checked by the build."""
    updates = {}
    joint_names = set(joint_names)
    defaults = _default_trial()

    def kept(given: dict, default: dict, user_set: bool) -> dict:
        from_default = not user_set or set(default) <= set(given)
        return {j: v for j, v in given.items() if j in joint_names or not (from_default and default.get(j) == v)}

    held = kept(trial.trajectory.held_deg, defaults.trajectory.held_deg, "held_deg" in trial.trajectory.model_fields_set)
    trajectory = trial.trajectory
    if held != trial.trajectory.held_deg:
        trajectory = trial.trajectory.model_copy(update={"held_deg": held})
        updates["trajectory"] = trajectory
    weights_set = "weights" in trial.cmc.model_fields_set
    weights = kept(trial.cmc.weights, defaults.cmc.weights, weights_set)
    if not weights_set or set(defaults.cmc.weights) <= set(trial.cmc.weights):
        for joint in motion_joints(trajectory):
            if joint in joint_names and joint not in weights:
                weights[joint] = DEFAULT_TRACKING_WEIGHT
    if weights != trial.cmc.weights:
        updates["cmc"] = trial.cmc.model_copy(update={"weights": weights})
    if actuator_names is not None and "exotendons" not in trial.model_fields_set:
        present = [name for name in trial.exotendons if name in set(actuator_names)]
        if present != trial.exotendons:
            updates["exotendons"] = present
    return trial.model_copy(update=updates) if updates else trial


def build_model(trial: TrialSpec, source: Path | str = "spec", tracked: list[str] | None = None) -> BuiltModel:
    """Compile ``trial.model`` with the trial's edits and the reserve actuators for the tracked joints.

    Spring stiffness (k1-k4, N/m), misalignment (mm), ``design`` values (the model regenerated from the
    parameter tables), muscle and joint edits are applied to the MJCF before MuJoCo compiles it. The
    returned ``trial`` is the spec with its defaults fitted to the model (joints or actuators the model
    lacks dropped): use it for the reference and the CMC.

    Parameters
    ----------
    trial : TrialSpec
        The trial to build.
    source : Path or str, default ``"spec"``
        Where the spec came from, for error messages (a YAML path).
    tracked : list of str, optional
        Joints that get a reserve actuator (default: the trial's reserve joints, or its tracked finger joints).

    Returns
    -------
    BuiltModel
        ``model`` (``mujoco.MjModel``), ``path``, ``build_s`` (compile time, s), joint and actuator names,
        the indices of muscles, exotendons, reserves and residuals, and the spring tendons' ids.

    Raises
    ------
    ModelError
        The model file is missing or does not compile, or lacks a joint, actuator or tendon the spec names.
    SpecError
        A ``design`` value for a model the generator did not write, or an edit out of range.

    Examples
    --------
    >>> from fingerexo_cli import build_model, load_trial
    >>> built = build_model(load_trial("configs/healthy.yaml"))
    >>> built.model.nu, built.actuator_names[:2]
    (10, ['FDSI', 'FDPI'])
    """
    start = time.perf_counter()
    path = Path(trial.model)
    if not path.is_file():
        raise ModelError(f"{source}: field 'model': model file not found: {path}")
    if path.suffix in (".yaml", ".yml"):          # a mount file: the exoskeleton module on a host model
        if trial.design:
            raise SpecError(f"{source}: field 'design': {path.name} mounts the device on a host model; its "
                            "device values are the mount file's 'design' (the host's own are the host's)")
        spec = _mounted_copy(path)
        roles = mounted_roles(spec)
        names = {j.name for j in spec.joints}
        if roles and any(j not in names for j in trial.trajectory.joints if j in roles["joints"]):
            data = translate_trial(trial.model_dump(mode="json", exclude_unset=True), roles)
            data["model"] = str(path)
            try:
                trial = TrialSpec.model_validate(data)
            except ValueError as exc:
                raise SpecError(f"{source}: the finger's trial in {path.name}'s names: {one_line(exc)}") from None
    else:
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except Exception as exc:
            raise ModelError(f"{path}: cannot load MJCF: {str(exc).splitlines()[0]}") from None
    if trial.design:
        spec = _regenerate(spec, trial.design, path, source)
    trial = resolve_model_defaults(trial, [j.name for j in spec.joints], [a.name for a in spec.actuators])

    tendons = _named(spec.tendons)
    joints = _named(spec.joints)
    actuators = _named(spec.actuators)
    _check_trajectory_names(trial, joints, source)

    spring_edits: dict[str, float] = {}          # numeric edits: applied to the compiled model (below)
    muscle_edits: dict[str, tuple[float, float]] = {}
    joint_edits: dict[str, tuple[float, float]] = {}
    prefixes = mounted_prefixes(spec) or [""]
    spring_names = [p + k for p in prefixes for k in SPRINGS]
    settings = {name: (name, getattr(trial, name)) for name in SPRINGS}
    settings.update({name: (f"springs.{name}", value) for name, value in trial.springs.items()})
    for name, (field_name, value) in settings.items():
        if value is not None:
            if name not in tendons or name not in spring_names:
                raise SpecError(f"{source}: field '{field_name}': the model has no spring tendon '{name}'"
                                + (f" (its springs: {', '.join(n for n in spring_names if n in tendons)})"
                                   if field_name.startswith("springs.") else ""))
            spring_edits[name] = float(value)
    misalignment = None
    if trial.misalignment_mm is not None:
        misalignment = _apply_misalignment(spec, trial.misalignment_mm, source)

    _check_names("actuator", "muscles", trial.muscles, actuators, source)
    for name, edit in trial.muscles.items():
        actuator = actuators[name]
        if actuator.gaintype != mujoco.mjtGain.mjGAIN_MUSCLE:
            raise SpecError(f"{source}: field 'muscles.{name}': actuator '{name}' is not a muscle")
        if edit.f0_scale != 1.0 and np.array(actuator.gainprm)[2] <= 0:
            raise SpecError(f"{source}: field 'muscles.{name}.f0_scale': muscle '{name}' has no explicit force")
        muscle_edits[name] = (edit.f0_scale, edit.l_opt_scale)

    _check_names("joint", "joints", trial.joints, joints, source)
    for name, edit in trial.joints.items():
        joint_edits[name] = (edit.stiffness_scale, edit.damping_scale)

    tracked = list(tracked if tracked is not None else trial.cmc.weights)
    _check_names("joint", "cmc.weights", tracked, joints, source)
    if trial.cmc.reserve_joints is not None:
        reserved = list(trial.cmc.reserve_joints)
        _check_names("joint", "cmc.reserve_joints", reserved, joints, source)
        for name in reserved:
            if joints[name].type not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise SpecError(f"{source}: field 'cmc.reserve_joints': joint '{name}' is a "
                                f"{joints[name].type.name[6:].lower()} joint; a reserve acts on one hinge or "
                                "slide (a free root gets its six residuals without asking)")
    else:
        reserved = [j for j in tracked if trial.cmc.weights.get(j, 0.0) >= trial.cmc.primary_weight]
    reserve_joint = []
    for name in reserved:
        reserve = spec.add_actuator()
        reserve.name = RESERVE_PREFIX + name
        reserve.target = name
        reserve.trntype = mujoco.mjtTrn.mjTRN_JOINT
        reserve.gear = [trial.cmc.reserve_torque_Nm, 0, 0, 0, 0, 0]
        reserve.ctrllimited = 1
        reserve.ctrlrange = [-trial.cmc.reserve_limit, trial.cmc.reserve_limit]
        reserve_joint.append(name)
    residual_joint = [j.name for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    for name in residual_joint:
        if not name:
            raise ModelError(f"{path}: a free joint has no name; the CMC's residuals need one to act on")
        for k, axis in enumerate(RESIDUAL_AXES):
            residual = spec.add_actuator()
            residual.name = f"{RESIDUAL_PREFIX}{name}_{axis}"
            residual.target = name
            residual.trntype = mujoco.mjtTrn.mjTRN_JOINT
            gear = [0.0] * 6
            gear[k] = trial.cmc.residual_force_N if k < 3 else trial.cmc.residual_moment_Nm
            residual.gear = gear
            residual.ctrllimited = 1
            residual.ctrlrange = [-trial.cmc.residual_limit, trial.cmc.residual_limit]
    if trial.cmc.timestep_s is not None:
        spec.option.timestep = trial.cmc.timestep_s

    numeric = (spring_edits, muscle_edits, joint_edits)
    if _edits_apply_after_compile(spec, *numeric):
        key = _structure_key(path, trial, misalignment, reserve_joint, residual_joint)
        model = copy.copy(_compiled(spec, key, path))
        _apply_numeric_edits(model, *numeric)
    else:                                   # a value the compiler derives from them: edit the spec, compile
        _apply_numeric_edits_to_spec(spec, *numeric)
        model = _compile(spec, path)

    actuator_names = list(named(model).actuator_names)
    ours = (RESERVE_PREFIX, RESIDUAL_PREFIX)
    addressable = [n for n in actuator_names if not n.startswith(ours)]   # not this package's reserves
    _check_names("actuator", "excitation_bounds", trial.excitation_bounds, addressable, source)
    _check_names("actuator", "aggregate_muscles", trial.aggregate_muscles or [], addressable, source)
    reserve_ids = np.array([actuator_names.index(RESERVE_PREFIX + j) for j in reserve_joint], dtype=int)
    residual_ids = np.array([actuator_names.index(f"{RESIDUAL_PREFIX}{j}_{a}") for j in residual_joint
                             for a in RESIDUAL_AXES], dtype=int)
    added = set(reserve_ids) | set(residual_ids)
    muscle_ids = np.array([i for i in range(model.nu) if i not in added], dtype=int)
    if muscle_ids.size == 0:
        raise ModelError(f"{source}: field 'model': {path.name} has no actuator for the CMC to drive (muscles, "
                         "motors or exotendons); only the reserves this package adds")
    for i in muscle_ids:
        supported = (mujoco.mjtDyn.mjDYN_MUSCLE, mujoco.mjtDyn.mjDYN_NONE, mujoco.mjtDyn.mjDYN_FILTER)
        if int(model.actuator_dyntype[i]) not in {int(t) for t in supported}:
            raise ModelError(f"{path}: actuator '{actuator_names[i]}': activation dynamics type "
                             f"{model.actuator_dyntype[i]} is not supported by the CMC")
    if "exotendons" in trial.model_fields_set:      # the default names this package's device: may be absent
        _check_names("actuator", "exotendons", trial.exotendons, addressable, source)
    exotendon_ids = np.array([actuator_names.index(n) for n in trial.exotendons if n in actuator_names], dtype=int)
    springs = {name: model.tendon(name).id for name in spring_names if name in tendons}
    if misalignment is None and "misalignment_mm" in {n.name for n in spec.numerics}:
        misalignment = float(spec.numeric("misalignment_mm").data[0])
    return BuiltModel(
        model=model, path=path, build_s=time.perf_counter() - start,
        joint_names=list(named(model).joint_names), actuator_names=actuator_names,
        muscle_ids=muscle_ids, exotendon_ids=exotendon_ids, reserve_ids=reserve_ids,
        reserve_joint=reserve_joint, spring_tendon_ids=springs, residual_ids=residual_ids,
        residual_joint=residual_joint, misalignment_mm=misalignment, trial=trial,
        roles=mounted_roles(spec) if path.suffix in (".yaml", ".yml") else None)
