"""The exoskeleton module on a finger of a host model (any MJCF hand: MyoSuite's MyoHand, say).

The device is the one of ``models/finger_exo.xml`` (Agarwal et al. 2016, §3.1: three links strapped to
the phalanges, springs k1-k4 across hinges offset ``misalignment_mm`` dorsally from the finger's joints,
exotendons TFD, TFP and TE over pulleys at the joints), built from the same parameter tables
(``anatomy``: pulley radii, guide height and clearance, link and cuff masses, the actuators' muscle-type
gain) and the same design values (``anatomy.design_for``: the default's calibrated device), placed by the
host's own geometry: each joint's anchor and axis and each phalanx's length come from the compiled host
at ``qpos0``, so the links, spring posts and guides follow the host's segments. Only the device's values
of the design apply (the finger's own — muscle forces, wrist, PIP/DIP stiffness — are the host's).

A mount file (YAML) names the host and the fingers that get a module; the host file is read, never
copied or edited::

    host: ../../shared/external/myo_sim/hand/myohand.xml     # relative to this file
    modules:
      - base: secondmc                                      # the body the device's base is strapped to
        segments: {proxph: proxph2, midph: midph2, distph: distph2}
        joints: {mcp: mcp2_flexion, pip: pm2_flexion, dip: md2_flexion}
        prefix: ""              # before every part's name: k1-k4, TFD, TFP, TE (a second module: "middle_")
        design: {misalignment_mm: 5}   # device values of anatomy.Design (default: the calibrated device)

Positions are computed in world coordinates at ``qpos0`` and written into each host body's frame, as
:func:`fingerexo_cli.model.generate._exo_parts` does in the finger's (whose frames are all parallel).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from pydantic import Field

from fingerexo_cli.config.base import Strict, load_yaml_as
from fingerexo_cli.config.trial import TrajectorySpec
from fingerexo_cli.errors import ModelError, SpecError
from fingerexo_cli.model import anatomy as A
from fingerexo_cli.names import EXO_JOINTS, EXOTENDONS, SPRINGS

SEGMENTS = ("proxph", "midph", "distph")
JOINT_OF = {"proxph": "mcp", "midph": "pip", "distph": "dip"}
PARENT = {"proxph": "base", "midph": "proxph", "distph": "midph"}
DEVICE_VALUES = ("misalignment_mm", "spring_post_mm", "k4_axial_mm", "k4_lateral_mm", "exotendon_f0_N",
                 "exotendon_fpmax", "exotendon_range_centre", "pulley_scale", "strap_damping")
EXOTENDON_ORIGIN_M = 0.06          # the actuators' cable exits on the base, proximal of MCP (as the finger's)


class RolesSpec(Strict):
    """What the finger's trials (``configs/healthy.yaml``, the experiments, ``fingerexo reproduce``) name,
    in the host's names: a trial written for the finger then runs on the host as it is."""

    muscles: dict[str, str] = Field(default_factory=dict,
                                    description="FDSI, FDPI, EDCI, EIP -> the host's muscles of this finger")
    held_deg: dict[str, float] = Field(default_factory=dict,
                                       description="host joints a translated trial holds, deg (the wrist, ...)")
    rest_offset_deg: dict[str, float] = Field(
        default_factory=dict, description="mcp, pip, dip -> how far into flexion a translated motion starts, deg "
                                          "(a host whose joints sit on their stops at 0)")


class ModuleSpec(Strict):
    """One exoskeleton module: the finger of the host it goes on."""

    base: str = Field(description="host body the device's base is strapped to (the finger's metacarpal)")
    segments: dict[str, str] = Field(description="proxph, midph, distph -> the host's phalanx bodies")
    joints: dict[str, str] = Field(description="mcp, pip, dip -> the host's flexion hinges")
    prefix: str = Field("", description="put before the name of every part of the module")
    topology: str = Field(A.DEFAULT_TOPOLOGY, description="strapped (links fixed to the straps) or rocking")
    design: dict[str, float] = Field(default_factory=dict, description="device values of anatomy.Design")
    roles: RolesSpec | None = Field(None, description="the finger's names in the host's, for the finger's trials")


class MountSpec(Strict):
    """The exoskeleton modules on a host model's fingers."""

    host: Path = Field(description="host MJCF (relative to the mount file's folder); read, never edited")
    modules: list[ModuleSpec] = Field(min_length=1, description="one module per finger")


MOUNT_TEXT = "fingerexo_mount"      # custom text of a mounted model: its modules' prefixes (JSON)


@dataclass
class HostFinger:
    """A host finger's geometry at ``qpos0``, in world coordinates (m; unit vectors)."""

    joint_pos: dict[str, np.ndarray] = field(default_factory=dict)   # anchor of the joint at the segment's base
    axis: dict[str, np.ndarray] = field(default_factory=dict)        # flexion axis (positive = flexion)
    long_axis: dict[str, np.ndarray] = field(default_factory=dict)   # distal direction of the segment
    dorsal: dict[str, np.ndarray] = field(default_factory=dict)      # long x axis
    length: dict[str, float] = field(default_factory=dict)


def read_mount(path: Path | str) -> tuple[MountSpec, Path]:
    """The mount file, validated, and its host file's path. Raises SpecError (file + field)."""
    path = Path(path)
    mount = _validated(path)
    host = (path.parent / mount.host).resolve()
    if not host.is_file():
        raise ModelError(f"{path}: field 'host': host model not found: {host}")
    return mount, host


def _validated(path: Path) -> MountSpec:
    mount = load_yaml_as(MountSpec, path)
    prefixes = [m.prefix for m in mount.modules]
    if len(set(prefixes)) != len(prefixes):
        raise SpecError(f"{path}: field 'modules': two modules share the prefix {prefixes!r}; give each its own")
    for k, module in enumerate(mount.modules):
        where = f"modules.{k}"
        for key, wanted in (("segments", SEGMENTS), ("joints", tuple(JOINT_OF.values()))):
            given = getattr(module, key)
            if set(given) != set(wanted):
                raise SpecError(f"{path}: field '{where}.{key}': needs exactly {', '.join(wanted)}, "
                                f"got {', '.join(given)}")
        if module.topology not in A.TOPOLOGIES:
            raise SpecError(f"{path}: field '{where}.topology': {module.topology!r} is not one of "
                            f"{', '.join(A.TOPOLOGIES)}")
        for name, value in module.design.items():
            if name not in DEVICE_VALUES:
                raise SpecError(f"{path}: field '{where}.design.{name}': not a device value "
                                f"(allowed: {', '.join(DEVICE_VALUES)})")
            lo, hi, why = A.DESIGN_BOUNDS.get(name, (-np.inf, np.inf, ""))
            if not lo <= value <= hi:
                raise SpecError(f"{path}: field '{where}.design.{name}': {value:g} is outside [{lo:g}, {hi:g}] "
                                f"({why})")
    return mount


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def host_finger(model: mujoco.MjModel, module: ModuleSpec, source: str) -> HostFinger:
    """The finger's joints and segments in the compiled host at ``qpos0``."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    finger = HostFinger()
    for seg in SEGMENTS:
        name = module.joints[JOINT_OF[seg]]
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ModelError(f"{source}: field 'joints.{JOINT_OF[seg]}': the host has no hinge joint '{name}'")
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, module.segments[seg])
        if body < 0 or model.jnt_bodyid[jid] != body:
            raise ModelError(f"{source}: field 'segments.{seg}': joint '{name}' does not move host body "
                             f"'{module.segments[seg]}'")
        finger.joint_pos[seg] = data.xanchor[jid].copy()
        finger.axis[seg] = _unit(data.xaxis[jid])
    for here, there in (("proxph", "midph"), ("midph", "distph")):
        step = finger.joint_pos[there] - finger.joint_pos[here]
        finger.long_axis[here], finger.length[here] = _unit(step), float(np.linalg.norm(step))
    # the distal phalanx continues the middle one; its length scaled from the finger model's proportions
    finger.long_axis["distph"] = finger.long_axis["midph"]
    middle = np.linalg.norm(np.array(A.FINGER_JOINTS[2].pos_m))
    finger.length["distph"] = finger.length["midph"] * A.DISTAL_LENGTH_M / float(middle)
    for seg in SEGMENTS:
        finger.dorsal[seg] = _unit(np.cross(finger.long_axis[seg], finger.axis[seg]))
    return finger


class _Frames:
    """World points and directions written into a host or module body's frame (at ``qpos0``)."""

    def __init__(self):
        self.pos: dict[str, np.ndarray] = {}
        self.rot: dict[str, np.ndarray] = {}

    def add(self, body: str, pos, rot) -> None:
        self.pos[body], self.rot[body] = np.asarray(pos, float), np.asarray(rot, float).reshape(3, 3)

    def point(self, body: str, world) -> np.ndarray:
        return self.rot[body].T @ (np.asarray(world) - self.pos[body])

    def vector(self, body: str, world) -> np.ndarray:
        return self.rot[body].T @ np.asarray(world)


def _quat_z_to(direction: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, np.asarray(direction, float))
    return quat


def _sample_range(model: mujoco.MjModel, tendon_ids: list[int], joint_ids: list[int], n: int = 7) -> np.ndarray:
    """Lengths of the tendons over a grid of the finger's three joint ranges (others at ``qpos0``)."""
    data = mujoco.MjData(model)
    grids = [np.linspace(*model.jnt_range[j], n) for j in joint_ids]
    lengths = []
    for q in itertools.product(*grids):
        data.qpos[:] = model.qpos0
        for j, value in zip(joint_ids, q):
            data.qpos[model.jnt_qposadr[j]] = value
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        lengths.append(data.ten_length[tendon_ids].copy())
    return np.array(lengths)


def mounted_spec(path: Path | str) -> mujoco.MjSpec:
    """The host's MjSpec with an exoskeleton module on each finger the mount file names."""
    path = Path(path)
    mount, host_path = read_mount(path)
    try:
        spec = mujoco.MjSpec.from_file(str(host_path))
        host = spec.compile()
    except Exception as exc:
        raise ModelError(f"{host_path}: cannot load MJCF: {str(exc).splitlines()[0]}") from None
    for k, module in enumerate(mount.modules):
        for body in (module.base, *module.segments.values()):
            if spec.body(body) is None:
                raise ModelError(f"{path}: field 'modules.{k}': the host has no body '{body}'")
        finger = host_finger(host, module, f"{path}: modules.{k}")
        design = A.design_for(module.topology).with_values(**module.design)
        add_module(spec, host, module, finger, design)
    record = {"prefixes": [m.prefix for m in mount.modules]}
    roled = [m for m in mount.modules if m.roles is not None]
    if roled:
        module = roled[0]
        record["roles"] = {"joints": dict(module.joints), **module.roles.model_dump()}
    spec.add_text(name=MOUNT_TEXT, data=json.dumps(record))
    return spec


def _mount_record(spec: mujoco.MjSpec) -> dict | None:
    for text in spec.texts:
        if text.name == MOUNT_TEXT:
            return json.loads(text.data)
    return None


def mounted_prefixes(spec: mujoco.MjSpec) -> list[str] | None:
    """The module prefixes of a mounted model (``None`` for any other model)."""
    record = _mount_record(spec)
    return None if record is None else list(record["prefixes"])


def mounted_roles(spec: mujoco.MjSpec) -> dict | None:
    """The roles of a mounted model's first module that has them: ``joints`` and ``muscles`` (finger name
    -> host name), ``held_deg``, ``rest_offset_deg``; ``None`` where there are none."""
    record = _mount_record(spec)
    return None if record is None else record.get("roles")


def translate_trial(data: dict, roles: dict) -> dict:
    """A trial mapping written for the finger (joints mcp/pip/dip, muscles FDSI/FDPI/EDCI/EIP) in the
    host's names: every key and value that names a finger joint or muscle renamed, the motion started
    ``rest_offset_deg`` into flexion, ``held_deg`` added, and the Eq. 4 and Eq. 7-8 summaries taken over
    the finger's joints and muscles (``aggregate_joints``, ``aggregate_muscles``) unless the trial names
    its own. Names the roles do not know are left as they are."""
    joints, muscles = roles["joints"], roles["muscles"]
    out = json.loads(json.dumps(data, default=str))

    def renamed(mapping: dict, names: dict) -> dict:
        return {names.get(k, k): v for k, v in mapping.items()}

    trajectory = out.get("trajectory", {})
    moved = {}
    for name, motion in trajectory.get("joints", {}).items():
        motion = dict(motion)
        shift = roles["rest_offset_deg"].get(name, 0.0)
        if shift:
            motion["offset_deg"] = motion.get("offset_deg", motion.get("amplitude_deg", 0.0)) + shift
        moved[joints.get(name, name)] = motion
    if "joints" in trajectory:
        trajectory["joints"] = moved
    if "coupled" in trajectory:
        trajectory["coupled"] = {joints.get(k, k): {**c, "source": joints.get(c.get("source"), c.get("source"))}
                                 for k, c in trajectory["coupled"].items()}
    elif "joints" in trajectory and "dip" in joints:     # the default couples DIP to PIP (paper Eq. 1)
        trajectory["coupled"] = {joints["dip"]: {"source": joints["pip"], "ratio": 2.0 / 3.0}}
    held = trajectory.get("held_deg", TrajectorySpec().held_deg)    # the default holds the exo joints at 0
    trajectory["held_deg"] = {**renamed(held, joints), **roles["held_deg"]}
    out["trajectory"] = trajectory
    cmc = out.get("cmc", {})
    if "weights" in cmc:
        cmc["weights"] = renamed(cmc["weights"], joints)
    if cmc.get("reserve_joints") is not None:
        cmc["reserve_joints"] = [joints.get(j, j) for j in cmc["reserve_joints"]]
    out["cmc"] = cmc
    for key, names in (("joints", joints), ("muscles", muscles), ("excitation_bounds", muscles)):
        if key in out:
            out[key] = renamed(out[key], names)
    out["aggregate_joints"] = [joints.get(j, j) for j in out.get("aggregate_joints") or ("mcp", "pip", "dip")]
    if muscles:
        out["aggregate_muscles"] = [muscles.get(m, m) for m in out.get("aggregate_muscles") or muscles]
    return out


def role_aliases(metrics: dict, roles: dict) -> dict:
    """The metrics again under the finger's names (``rms_deg_mcp`` beside ``rms_deg_mcp2_flexion``), so that
    what reads a finger trial's metrics (the experiments, the scorecard) reads a host's."""
    host_to_role = {host: role for role, host in {**roles["joints"], **roles["muscles"]}.items() if host != role}
    aliases = {}
    for key, value in metrics.items():
        for host, role in host_to_role.items():
            if key.endswith("_" + host):
                aliases.setdefault(key[: -len(host)] + role, value)
    return {**metrics, **{k: v for k, v in aliases.items() if k not in metrics}}


def add_module(spec: mujoco.MjSpec, host: mujoco.MjModel, module: ModuleSpec, finger: HostFinger,
               design: A.Design) -> None:
    """Add links, springs, exotendons and their actuators to ``spec`` (see the module docstring)."""
    p = module.prefix
    data = mujoco.MjData(host)
    mujoco.mj_kinematics(host, data)
    frames = _Frames()
    host_body = {"base": module.base, **module.segments}
    for role, name in host_body.items():
        bid = host.body(name).id
        frames.add(role, data.xpos[bid], data.xmat[bid])
    u = finger.long_axis
    n = finger.dorsal
    strap = {seg: finger.joint_pos[seg] + 0.5 * finger.length[seg] * u[seg] for seg in SEGMENTS}
    mis, post = design.misalignment_mm / 1000.0, design.spring_post_mm / 1000.0
    k4_axial, k4_lateral = design.k4_axial_mm / 1000.0, design.k4_lateral_mm / 1000.0
    rocking = design.topology == "rocking"

    # links (and, rocking, the cuffs that carry the guides), each a child of its phalanx
    link_role, cuff_role = {}, {}
    for seg in SEGMENTS:
        parent = spec.body(host_body[seg])
        rot = frames.rot[seg]
        link = parent.add_body(name=f"{p}exo_{seg}_link", pos=frames.point(seg, strap[seg]))
        frames.add(f"link_{seg}", strap[seg], rot)
        link_role[seg] = (link, f"link_{seg}")
        length = 0.9 * finger.length[seg]
        _rod(link, A.EXO_LINK_MASS_KG[seg], length, frames.vector(seg, u[seg]), np.zeros(3))
        link.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.0015, 0, 0],
                      fromto=np.concatenate([frames.vector(seg, -0.5 * length * u[seg] + 0.012 * n[seg]),
                                             frames.vector(seg, 0.5 * length * u[seg] + 0.012 * n[seg])]),
                      contype=0, conaffinity=0, group=1, rgba=[0.2, 0.45, 0.8, 1])
        if rocking:
            link.add_joint(name=f"{p}{dict(zip(SEGMENTS, EXO_JOINTS))[seg]}", type=mujoco.mjtJoint.mjJNT_HINGE,
                           axis=frames.vector(seg, finger.axis[seg]), damping=design.strap_damping,
                           limited=mujoco.mjtLimited.mjLIMITED_FALSE)
            cuff = parent.add_body(name=f"{p}cuff_{seg}")
            frames.add(f"cuff_{seg}", frames.pos[seg], rot)
            _rod(cuff, A.CUFF_MASS_KG[seg], finger.length[seg], frames.vector(seg, u[seg]),
                 frames.point(seg, strap[seg]))
            cuff_role[seg] = (cuff, f"cuff_{seg}")

    def site(role_body: tuple, name: str, world, dorsal=None):
        body, role = role_body
        s = body.add_site(name=f"{p}{name}", pos=frames.point(role, world), size=[0.0008, 0, 0], group=3)
        if dorsal is not None:
            s.userdata = list(frames.vector(role, dorsal))
        return s

    base = (spec.body(module.base), "base")
    phalanx = {seg: (spec.body(host_body[seg]), seg) for seg in SEGMENTS}
    j = finger.joint_pos
    a1 = finger.axis["proxph"]
    # springs: k3 at MCP, k2 at PIP, k1 at DIP from the offset hinge point to a socket post_mm above it;
    # k4 from the base beside k3 to a socket k4_axial_mm along the proximal link
    site(base, "k3_base", j["proxph"] + mis * n["proxph"], n["proxph"])
    site(base, "k4_base", j["proxph"] + mis * n["proxph"] + k4_lateral * a1, n["proxph"])
    site(link_role["proxph"], "k3_socket", j["proxph"] + (mis + post) * n["proxph"], n["proxph"])
    site(link_role["proxph"], "k4_socket", j["proxph"] + mis * n["proxph"] + k4_lateral * a1
         + k4_axial * u["proxph"], n["proxph"])
    for parent, child, name in (("proxph", "midph", "k2"), ("midph", "distph", "k1")):
        site(link_role[parent], f"{name}_prox", j[child] + mis * n[child], n[child])
        site(link_role[child], f"{name}_socket", j[child] + (mis + post) * n[child], n[child])
    start = {"k3": "k3_base", "k4": "k4_base", "k2": "k2_prox", "k1": "k1_prox"}
    rest = {"k3": post, "k2": post, "k1": post, "k4": k4_axial}
    for name in SPRINGS:
        tendon = spec.add_tendon(name=f"{p}{name}", stiffness=[A.HEALTHY_SPRINGS_N_PER_M[name], 0, 0],
                                 springlength=[rest[name], rest[name]], rgba=[0.9, 0.6, 0.1, 1], width=0.0006)
        tendon.wrap_site(f"{p}{start[name]}")
        tendon.wrap_site(f"{p}{name}_socket")

    # exotendons: from the base over each crossed joint's pulley, between guides before and after it
    h, clearance = A.EXOTENDON_GUIDE_HEIGHT_M, A.EXOTENDON_GUIDE_CLEARANCE_M
    guides = cuff_role if rocking else link_role
    paths = {}
    for name, pulleys in A.EXOTENDON_PULLEYS_M.items():
        side = -A.EXOTENDON_SIDE[name]
        tendon = spec.add_tendon(name=f"{p}{name}_path", rgba=[0.8, 0.2, 0.2, 1], width=0.0005)
        origin = j["proxph"] - EXOTENDON_ORIGIN_M * u["proxph"] + side * h * n["proxph"]
        site(base, f"{name}_origin", origin)
        tendon.wrap_site(f"{p}{name}_origin")
        for k, (seg, radius) in enumerate(pulleys.items()):
            radius *= design.pulley_scale
            parent = PARENT[seg]
            holder = base if parent == "base" else guides[parent]
            if k == 0:
                site(holder, f"{name}_{seg}_in", j[seg] - (radius + clearance) * u[seg] + side * h * n[seg])
                tendon.wrap_site(f"{p}{name}_{seg}_in")
            on = base if parent == "base" else phalanx[parent]
            body, role = on
            body.add_geom(name=f"{p}{name}_pulley_{seg}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                          size=[radius, 0.004, 0], pos=frames.point(role, j[seg]),
                          quat=_quat_z_to(frames.vector(role, finger.axis[seg])),
                          contype=0, conaffinity=0, group=3, mass=0)
            side_site = site(on, f"{name}_pulley_{seg}_side", j[seg] + side * (radius + 0.003) * n[seg])
            last = k + 1 == len(pulleys)
            along = (radius + clearance) if last else 0.5 * finger.length[seg]
            site(guides[seg], f"{name}_{seg}_out", j[seg] + along * u[seg] + side * h * n[seg])
            tendon.wrap_geom(f"{p}{name}_pulley_{seg}", side_site.name)
            tendon.wrap_site(f"{p}{name}_{seg}_out")
        paths[name] = tendon

    c, w = design.exotendon_range_centre, A.EXOTENDON_OPERATING_WIDTH
    r0, r1 = c - 0.5 * w, c + 0.5 * w
    draft = spec.compile()
    ids = [draft.tendon(f"{p}{name}_path").id for name in EXOTENDONS]
    joints = [draft.joint(module.joints[JOINT_OF[seg]]).id for seg in SEGMENTS]
    lengths = _sample_range(draft, ids, joints)
    for k, name in enumerate(EXOTENDONS):
        gain = [r0, r1, design.exotendon_f0_N, 1.0, A.MUSCLE_LMIN, A.MUSCLE_LMAX, A.EXOTENDON_VMAX, 1.0, 1.0, 0.0]
        actuator = spec.add_actuator(name=f"{p}{name}", target=f"{p}{name}_path", trntype=mujoco.mjtTrn.mjTRN_TENDON,
                                     dyntype=mujoco.mjtDyn.mjDYN_MUSCLE, gaintype=mujoco.mjtGain.mjGAIN_MUSCLE,
                                     dynprm=[A.EXOTENDON_TAU_S, A.EXOTENDON_TAU_S, 0] + [0] * 7,
                                     gainprm=gain, ctrllimited=1, ctrlrange=[0, 1],
                                     lengthrange=[float(lengths[:, k].min()), float(lengths[:, k].max())])
        if design.exotendon_fpmax > 0:
            actuator.biastype = mujoco.mjtBias.mjBIAS_MUSCLE
            actuator.biasprm = gain[:7] + [design.exotendon_fpmax, 1.0, 0.0]
    if not any(nm.name == "misalignment_mm" for nm in spec.numerics):      # a trial's misalignment_mm
        # moves every module's offset sites by its change from the first module's value
        spec.add_numeric(name="misalignment_mm", data=[design.misalignment_mm], size=1)



def _rod(body, mass: float, length: float, direction: np.ndarray, centre: np.ndarray) -> None:
    """A thin rod's inertia along ``direction`` (in the body's frame), centred at ``centre``."""
    radius = 0.004
    i_long = 0.5 * mass * radius ** 2
    i_cross = mass * (3 * radius ** 2 + length ** 2) / 12.0
    body.mass = mass
    body.ipos = centre
    body.iquat = _quat_z_to(direction)
    body.inertia = [i_cross, i_cross, i_long]
    body.explicitinertial = True
