"""Writes the MJCF models in ``models/`` from the parameter tables in :mod:`anatomy`.

The MJCF files are the model: every physical value lives in them (joint stiffness/damping/springref,
spring tendons k1-k4 with ``stiffness``, MuJoCo muscles with the Hill mapping below). This module is
how they were made, so every number in them can be traced back to a source or to a fit done here:

* Hill -> MuJoCo muscle mapping (rigid tendon, sources §6). MuJoCo normalises length as
  ``L = range0 + (len - lengthrange0) / L0`` with ``L0 = (lengthrange1 - lengthrange0)/(range1 - range0)``.
  With ``lengthrange`` = the musculotendon length range over the finger's joint ranges and
  ``range_i = (lengthrange_i - l_slack) / (l_opt cos(alpha))`` this gives ``L0 = l_opt cos(alpha)`` and
  ``L = (len - l_slack)/(l_opt cos(alpha))``: the Hill normalised fibre length of a rigid tendon with
  constant pennation. ``force = F0 cos(alpha)`` is the force along the tendon at optimal length.
* Forearm origin: the path proximal to the wrist is replaced by one fixed forearm site per muscle on the
  line proximal to its first wrist-level point. Its distance is chosen so that the musculotendon length at
  the middle of the finger's range (wrist neutral) equals the middle of the full-arm [MH] length range.
* Exotendon ``lengthrange`` is the excursion over the finger's joint ranges, mapped onto the normalised
  range ``EXOTENDON_OPERATING_RANGE`` so the actuator keeps most of its force over the whole motion.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from fingerexo_cli.io.store import committed_folder, write_text, final_path
from fingerexo_cli.model import anatomy as A
from fingerexo_cli.names import EXO_JOINT_OF_PHALANX, EXOTENDONS, SPRINGS

SEGMENTS = ("proxph", "midph", "distph")
EXO_JOINTS = EXO_JOINT_OF_PHALANX

# Muscle paths [HZ] §1.3: (body, point) from the wrist outward; ("wrap", geom) marks a wrapping surface.
# capitate points are converted to the secondmc frame (CMC2 weld at (0.014685, -0.03762, 0.005032)).
CMC2_OFFSET = np.array([0.014685, -0.03762, 0.005032])
PATHS = {
    "FDSI": [("capitate", (0.00889, -0.01366, -0.01387)), ("secondmc", (-0.00407, -0.00025, -0.00479)),
             ("secondmc", (0.00304, -0.02206, -0.00579)), ("wrap", "wrap_2ndmcp"),
             ("proxph", (0.00427, -0.03367, 0.00444)), ("wrap", "pulley_FDSI_pip"),
             ("midph", (0.00228, -0.02088, -0.00029))],
    "FDPI": [("capitate", (0.00896, -0.01168, -0.01212)), ("secondmc", (-0.00432, 0.00663, -0.00248)),
             ("secondmc", (0.0042, -0.02262, -0.00499)), ("wrap", "wrap_2ndmcp"),
             ("proxph", (0.00581, -0.03555, 0.00306)), ("wrap", "pulley_FDPI_pip"), ("midph", "A4"),
             ("wrap", "pulley_FDPI_dip"), ("distph", (0.00046, -0.0046, -0.00301))],
    "EDCI": [("secondmc", (0.00474, -0.02656, 0.01293)), ("proxph", (0.00192, -0.01101, 0.01021)),
             ("proxph", (0.00771, -0.04191, 0.01399)), ("wrap", "wrap_secondpm"),
             ("midph", (0.00123, -0.00941, 0.00581)), ("midph", (0.0026, -0.01959, 0.00363)),
             ("wrap", "wrap_secondmd"), ("distph", (0.00025, -0.0037, 0.00228))],
    "EIP": [("secondmc", (-0.01081, 0.01528, 0.00681)), ("secondmc", (0.00441, -0.02602, 0.01285)),
            ("proxph", (0.00171, -0.01033, 0.00947)), ("proxph", (0.00714, -0.04133, 0.01413)),
            ("wrap", "wrap_secondpm"), ("midph", (0.00115, -0.00899, 0.00597)),
            ("midph", (0.00294, -0.02043, 0.00377)), ("wrap", "wrap_secondmd"),
            ("distph", (0.00264, -0.01233, 0.00266))],
}
# Wrapping cylinders [HZ] §1.4: body, radius, translation, OpenSim body-fixed XYZ rotation, side.
# The 2ndmcp ellipsoid (5 x 5 x 30 mm) is a cylinder of r = 5 mm (sources §3.2).
WRAPS = {
    "wrap_2ndmcp": ("secondmc", 0.005, (0.0059, -0.0304, -0.0006), (1.48667, -1.29661, 2.43072), "-x"),
    "wrap_secondpm": ("proxph", 0.004, (0.0075, -0.0407, 0.0061), (0.741939, -1.47393, 0.709651), "dorsal"),
    "wrap_secondmd": ("midph", 0.003, (0.0036, -0.0243, 0.0003), (0.501782, -1.41302, 0.647343), "x"),
}


# Flexor pulleys (not in [HZ]; sources §3.2 flag, Lee et al. 2014): Holzbaur's flexor paths run straight
# from the proximal to the middle/distal phalanx, so their PIP/DIP moment arms grow from 2.5-3.9 mm to
# 7-8 mm with flexion (sources §3.2), below Ketchum's 8.3/9.8/6.5 mm (sources §3.1) and, with an active
# FDSI, steep enough to make the relaxed finger unstable (a negative joint stiffness of -F dr/dq).
# The annular pulleys hold the tendons at a near-constant moment arm: modelled as cylinders on the
# joint axes, radius = Ketchum's moment arm capped 0.5 mm inside Holzbaur's adjacent path point (a
# wrap needs both neighbours outside the cylinder). FDPI gets a middle-phalanx via point (A4 pulley,
# mid-segment, 5 mm palmar [ASSUMED]) between its PIP and DIP pulleys.
FLEXOR_PULLEYS = {   # name: (segment whose proximal joint it sits on, Ketchum radius m)
    "pulley_FDSI_pip": ("midph", 0.0083),
    "pulley_FDPI_pip": ("midph", 0.0098),
    "pulley_FDPI_dip": ("distph", 0.0065),
}
A4_DEPTH_M = 0.005


def _v(x) -> str:
    return " ".join(f"{float(c):.7g}" for c in np.ravel(x))


def _unit(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x / np.linalg.norm(x)


def _quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).ravel())
    return quat


def _quat_z_to(direction) -> np.ndarray:
    """Quaternion rotating local z onto ``direction`` (cylinder axes)."""
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, _unit(direction))
    return quat


def _opensim_xyz_matrix(angles) -> np.ndarray:
    a, b, c = angles
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return rx @ ry @ rz


@dataclass
class Geometry:
    """Segment frames at q = 0 (all body frames parallel to the secondmc frame)."""

    joint_pos: dict[str, np.ndarray] = field(default_factory=dict)   # joint position in parent frame
    axis: dict[str, np.ndarray] = field(default_factory=dict)        # unit joint axis
    long_axis: dict[str, np.ndarray] = field(default_factory=dict)   # unit segment direction (distal)
    length: dict[str, float] = field(default_factory=dict)           # segment length, m
    dorsal: dict[str, np.ndarray] = field(default_factory=dict)      # unit dorsal normal (long x axis)


def finger_geometry() -> Geometry:
    geo = Geometry()
    for i, joint in enumerate(A.FINGER_JOINTS):
        seg = joint.child
        geo.joint_pos[seg] = np.array(joint.pos_m)
        geo.axis[seg] = _unit(joint.axis)
        if i + 1 < len(A.FINGER_JOINTS):
            nxt = np.array(A.FINGER_JOINTS[i + 1].pos_m)
            geo.long_axis[seg], geo.length[seg] = _unit(nxt), float(np.linalg.norm(nxt))
        else:
            geo.long_axis[seg], geo.length[seg] = _unit(A.FINGERTIP_DIRECTION), A.DISTAL_LENGTH_M
        geo.dorsal[seg] = _unit(np.cross(geo.long_axis[seg], geo.axis[seg]))
    return geo


def _segment_inertial(seg: str, geo: Geometry) -> str:
    """[WU] mass and principal inertia with the centre of mass at mid-segment ([WU] §1.6 CALC row)."""
    spec = A.SEGMENT_INERTIA[seg]
    u = geo.long_axis[seg]
    v = _unit(np.cross(geo.axis[seg], u))
    w = np.cross(u, v)
    rot = np.column_stack([u, v, w])
    inertia = rot @ np.diag([spec.inertia_long, spec.inertia_perp1, spec.inertia_perp2]) @ rot.T
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    com = 0.5 * geo.length[seg] * u
    return f'<inertial pos="{_v(com)}" mass="{spec.mass_kg:.6g}" fullinertia="{_v(full)}"/>'


def _rod_inertial(mass: float, length: float, direction: np.ndarray, com: np.ndarray) -> str:
    """Thin rod of ``length`` along ``direction`` ([ASSUMED] shape for exo links and cuffs)."""
    u = _unit(direction)
    perp = mass * length**2 / 12.0
    inertia = perp * (np.eye(3) - np.outer(u, u)) + 1e-3 * perp * np.outer(u, u)
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    return f'<inertial pos="{_v(com)}" mass="{mass:.6g}" fullinertia="{_v(full)}"/>'


@dataclass
class Fitted:
    """Values fitted by :func:`write_models` (forearm distances, length ranges, MCP spring reference)."""

    forearm_distance_m: dict[str, float] = field(default_factory=dict)
    length_range_m: dict[str, tuple[float, float]] = field(default_factory=dict)
    spring_rest_m: dict[str, float] = field(default_factory=dict)
    mcp_springref_deg: float | None = None


def _path_points(muscle: str, geo: Geometry) -> list[tuple[str, np.ndarray | str]]:
    points = []
    for body, point in PATHS[muscle]:
        if body == "capitate":
            points.append(("secondmc", np.array(point) - CMC2_OFFSET))
        elif body == "wrap":
            points.append(("wrap", point))
        elif point == "A4":
            points.append((body, 0.5 * geo.length[body] * geo.long_axis[body] - A4_DEPTH_M * geo.dorsal[body]))
        else:
            points.append((body, np.array(point)))
    return points


def _flexor_pulley_radius(name: str, geo: Geometry) -> float:
    """Ketchum's moment arm, capped 0.5 mm inside the nearest Holzbaur path point beside the pulley."""
    seg, ketchum = FLEXOR_PULLEYS[name]
    parent = {"midph": "proxph", "distph": "midph"}[seg]
    centre_in_parent = geo.joint_pos[seg]
    axis = geo.axis[seg]
    limits = []
    for muscle in PATHS:
        pts = _path_points(muscle, geo)
        for k, (body, point) in enumerate(pts):
            if body == "wrap" and point == name:
                for nb_body, nb_point in (pts[k - 1], pts[k + 1]):
                    rel = nb_point - centre_in_parent if nb_body == parent else nb_point
                    limits.append(np.linalg.norm(rel - (rel @ axis) * axis))
    return float(min(ketchum, min(limits) - 0.0005))


def _mjcf(geo: Geometry, fitted: Fitted, with_exo: bool, design: A.Design, force_set: str = "holzbaur") -> str:
    passive = A.passive_joint_table(design.pip_dip_stiffness_scale, design.damping_ratio,
                                    pip_dip_springref_deg=design.pip_dip_springref_deg)
    if fitted.mcp_springref_deg is not None:
        passive["mcp"]["springref_deg"] = fitted.mcp_springref_deg
    fpmax = A.fit_fpmax()
    sites: dict[str, list[str]] = {b: [] for b in ("secondmc", *SEGMENTS)}
    wrap_geoms: dict[str, list[str]] = {b: [] for b in ("secondmc", *SEGMENTS)}
    exo_sites: dict[str, list[str]] = {s: [] for s in SEGMENTS}
    cuff_sites: dict[str, list[str]] = {s: [] for s in SEGMENTS}
    tendons: list[str] = []
    actuators: list[str] = []

    # Wrapping cylinders and their side sites
    for name, (body, radius, pos, rot, side) in WRAPS.items():
        rmat = _opensim_xyz_matrix(rot)
        wrap_geoms[body].append(
            f'<geom name="{name}" type="cylinder" size="{radius:.4g} 0.005" pos="{_v(pos)}" '
            f'quat="{_v(_quat_from_matrix(rmat))}" class="wrap"/>')
        if side == "dorsal":
            seg_dorsal = geo.dorsal[body] if body in geo.dorsal else np.array([0, 0, 1.0])
            side_pos = np.array(pos) + (radius + 0.003) * seg_dorsal
        else:
            sign = -1.0 if side.startswith("-") else 1.0
            side_pos = np.array(pos) + sign * (radius + 0.003) * rmat[:, 0]
        sites[body].append(f'<site name="{name}_side" pos="{_v(side_pos)}" class="wrapside"/>')

    for name, (seg, _) in FLEXOR_PULLEYS.items():
        parent = {"midph": "proxph", "distph": "midph"}[seg]
        radius = _flexor_pulley_radius(name, geo)
        centre = geo.joint_pos[seg]
        wrap_geoms[parent].append(
            f'<geom name="{name}" type="cylinder" size="{radius:.4g} 0.004" pos="{_v(centre)}" '
            f'quat="{_v(_quat_z_to(geo.axis[seg]))}" class="wrap"/>')
        sites[parent].append(f'<site name="{name}_side" pos="{_v(centre - (radius + 0.003) * geo.dorsal[seg])}" class="wrapside"/>')

    # Muscles: forearm origin + [HZ] path
    for spec in A.MUSCLES:
        points = _path_points(spec.name, geo)
        first = points[0][1]
        distance = fitted.forearm_distance_m.get(spec.name, 0.0) + A.wrist_length_change_m(spec.name, design.wrist_flexion_deg)
        origin = first + np.array([0.0, distance, 0.0])          # proximal = +y in the secondmc frame
        sites["secondmc"].append(f'<site name="{spec.name}_forearm" pos="{_v(origin)}" class="muscle_pt"/>')
        path = [f'<site site="{spec.name}_forearm"/>']
        for k, (body, point) in enumerate(points):
            if body == "wrap":
                path.append(f'<geom geom="{point}" sidesite="{point}_side"/>')
            else:
                sites[body].append(f'<site name="{spec.name}_P{k}" pos="{_v(point)}" class="muscle_pt"/>')
                path.append(f'<site site="{spec.name}_P{k}"/>')
        tendons.append(f'<spatial name="{spec.name}_path" class="muscle_path">\n      '
                       + "\n      ".join(path) + "\n    </spatial>")
        alpha = np.deg2rad(spec.pennation_deg)
        f0 = (spec.f0_hz_n if force_set == "holzbaur" else spec.f0_mobl_n) * design.muscle_f0_scale
        l_slack = spec.l_slack_mobl_m + design.tendon_slack_blend * (spec.l_slack_hz_m - spec.l_slack_mobl_m)
        l0 = spec.l_opt_m * np.cos(alpha)
        lr = fitted.length_range_m.get(spec.name, (l_slack + 0.75 * l0, l_slack + 1.25 * l0))
        rng = ((lr[0] - l_slack) / l0, (lr[1] - l_slack) / l0)
        actuators.append(
            f'<muscle name="{spec.name}" tendon="{spec.name}_path" force="{f0 * np.cos(alpha):.6g}" '
            f'lengthrange="{_v(lr)}" range="{_v(rng)}" lmin="{A.MUSCLE_LMIN}" lmax="{A.MUSCLE_LMAX}" '
            f'vmax="{A.MUSCLE_VMAX}" fpmax="{fpmax:.4g}" fvmax="{A.MUSCLE_FVMAX}" '
            f'timeconst="{A.MUSCLE_TAU_ACT_S} {A.MUSCLE_TAU_DEACT_S}" ctrlrange="0 1" class="muscle"/>'
            f'  <!-- F0 {f0:.6g} N x cos({spec.pennation_deg} deg); l_opt {spec.l_opt_m} m; '
            f"l_slack {l_slack:.6g} m ([MoBL] + {design.tendon_slack_blend:g} ([HZ] - [MoBL])) -->")

    if with_exo:
        _exo_parts(geo, fitted, design, sites, wrap_geoms, exo_sites, cuff_sites, tendons, actuators)

    def body_xml(i: int, indent: str) -> str:
        joint = A.FINGER_JOINTS[i]
        seg = joint.child
        prm = passive[joint.name]
        lo, hi = np.deg2rad(joint.range_deg)
        u = geo.long_axis[seg]
        lines = [f'{indent}<body name="{seg}" pos="{_v(joint.pos_m)}">',
                 f'{indent}  <joint name="{joint.name}" type="hinge" axis="{_v(geo.axis[seg])}" '
                 f'range="{lo:.6g} {hi:.6g}" stiffness="{prm["stiffness"]:.6g}" '
                 f'damping="{prm["damping"]:.6g}" springref="{np.deg2rad(prm["springref_deg"]):.6g}" '
                 f'armature="{A.JOINT_ARMATURE_KGM2:.6g}" '
                 f'solreflimit="{_v(A.JOINT_LIMIT_SOLREF)}" solimplimit="{_v(A.JOINT_LIMIT_SOLIMP)}"/>',
                 f'{indent}  {_segment_inertial(seg, geo)}',
                 f'{indent}  <geom name="{seg}_bone" type="capsule" fromto="0 0 0 {_v(0.95 * geo.length[seg] * u)}" '
                 f'size="{0.0085 - 0.0012 * i:.4g}" class="bone"/>']
        lines += [f"{indent}  {g}" for g in wrap_geoms[seg]]
        lines += [f"{indent}  {s}" for s in sites[seg]]
        if seg == "distph":
            lines.append(f'{indent}  <site name="fingertip" pos="{_v(geo.length[seg] * u)}" size="0.001"/>')
        if with_exo:
            lines += _exo_body_xml(seg, geo, design, exo_sites[seg], cuff_sites[seg], indent + "  ")
        if i + 1 < len(A.FINGER_JOINTS):
            lines.append(body_xml(i + 1, indent + "  "))
        lines.append(f"{indent}</body>")
        return "\n".join(lines)

    exo_note = ""
    if with_exo:
        values = json.dumps(design.as_dict(), sort_keys=True).replace('"', "&quot;")
        exo_note = (f'\n  <custom>\n    <numeric name="misalignment_mm" data="{design.misalignment_mm:g}"/>'
                    f'\n    <text name="fingerexo_design" data="{values}"/>\n  </custom>')
    secondmc_lines = "\n      ".join(wrap_geoms["secondmc"] + sites["secondmc"])
    model_name = f"finger_exo_{design.topology}" if with_exo else "finger"
    return f"""<!-- Generated by `fingerexo build-models` from fingerexo_cli/model/anatomy.py. Do not edit by hand:
     every value and its source is in anatomy.py and models/README.md. -->
<mujoco model="{model_name}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>{exo_note}
  <size nuser_site="3"/>
  <default>
    <default class="bone"><geom contype="0" conaffinity="0" rgba="0.93 0.87 0.78 1"/></default>
    <default class="wrap"><geom contype="0" conaffinity="0" group="3" rgba="0.4 0.6 0.9 0.4"/></default>
    <default class="wrapside"><site size="0.0005" group="3"/></default>
    <default class="muscle_pt"><site size="0.0007" group="4" rgba="0.8 0.2 0.2 1"/></default>
    <default class="exo_pt"><site size="0.0008" rgba="0.1 0.7 0.2 1"/></default>
    <default class="exo"><geom contype="0" conaffinity="0" rgba="0.3 0.3 0.35 1"/></default>
    <default class="muscle_path"><tendon width="0.0006" rgba="0.8 0.2 0.2 1"/></default>
    <default class="exotendon_path"><tendon width="0.0005" rgba="0.2 0.4 0.9 1"/></default>
    <default class="spring"><tendon width="0.0008" rgba="0.1 0.7 0.2 1"/></default>
    <default class="muscle"><muscle/></default>
  </default>
  <worldbody>
    <light pos="0 -0.3 0.3" dir="0 1 -1"/>
    <!-- The hand is palm-down with the forearm horizontal: Holzbaur's -y (distal) points along world +x
         and its +z (dorsal) along world +z, so gravity acts in the flexion plane. -->
    <body name="secondmc" quat="0.7071068 0 0 0.7071068">
      <inertial pos="0 -0.02 0" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
      <geom name="secondmc_bone" type="capsule" fromto="0 0.03 0 {_v(0.9 * np.array(A.FINGER_JOINTS[0].pos_m))}" size="0.009" class="bone"/>
      {secondmc_lines}
{body_xml(0, "      ")}
    </body>
  </worldbody>
  <tendon>
    {chr(10).join("    " + t for t in tendons).strip()}
  </tendon>
  <actuator>
    {chr(10).join("    " + a for a in actuators).strip()}
  </actuator>
</mujoco>
"""


def _exo_parts(geo, fitted, design: A.Design, sites, wrap_geoms, exo_sites, cuff_sites, tendons, actuators):
    """The 3-link exoskeleton: springs k1-k4, exotendon guides and pulleys, actuators.

    Across finger joint j the exoskeleton's hinge point E_j sits ``misalignment_mm`` dorsal of the
    anatomical axis on the proximal side (base or exo link j-1); a spring runs from E_j to a socket
    ``spring_post_mm`` above it on exo link j (k3 at MCP, k2 at PIP, k1 at DIP). k4 runs from the base, on
    the same offset hinge line ``k4_lateral_mm`` lateral of k3, to a socket ``k4_axial_mm`` along the
    proximal exo link: farther from the finger joint than k3, its reaction taken by the grounded base.
    With zero misalignment every spring has one end on its anatomical axis, so finger rotation leaves its
    length unchanged; with an offset, flexion stretches it.

    Topologies (:class:`anatomy.Design`): ``strapped`` fixes each exo link to its phalanx's strap and
    guides the exotendons on the links; ``rocking`` lets each link rock on a strap hinge at mid-segment
    (joints exo_prox/mid/dist) and guides the exotendons on cuffs strapped to the phalanges.
    """
    u1, n1, a1 = geo.long_axis["proxph"], geo.dorsal["proxph"], geo.axis["proxph"]
    o_mcp = geo.joint_pos["proxph"]
    strap = {seg: 0.5 * geo.length[seg] * geo.long_axis[seg] for seg in SEGMENTS}
    misalignment_m = design.misalignment_mm / 1000.0
    post_m = design.spring_post_mm / 1000.0
    k4_axial_m, k4_lateral_m = design.k4_axial_mm / 1000.0, design.k4_lateral_mm / 1000.0

    def site(container, name, pos, dorsal_dir=None):
        user = f' user="{_v(dorsal_dir)}"' if dorsal_dir is not None else ""
        container.append(f'<site name="{name}" pos="{_v(pos)}" class="exo_pt"{user}/>')

    # Base (on the metacarpal, grounded). Sites whose position moves with misalignment carry the dorsal
    # direction in `user` so the builder can set misalignment_mm (site += delta * user).
    site(sites["secondmc"], "k3_base", o_mcp + misalignment_m * n1, n1)
    site(sites["secondmc"], "k4_base", o_mcp + misalignment_m * n1 + k4_lateral_m * a1, n1)
    springs = {"k3": ("k3_base", "proxph"), "k2": ("k2_prox", "midph"), "k1": ("k1_prox", "distph")}
    site(exo_sites["proxph"], "k3_socket", misalignment_m * n1 + post_m * n1 - strap["proxph"], n1)
    site(exo_sites["proxph"], "k4_socket",
         misalignment_m * n1 + k4_lateral_m * a1 + k4_axial_m * u1 - strap["proxph"], n1)
    for parent, child, name in (("proxph", "midph", "k2"), ("midph", "distph", "k1")):
        n_child = geo.dorsal[child]
        site(exo_sites[parent], f"{name}_prox", geo.joint_pos[child] + misalignment_m * n_child - strap[parent],
             n_child)
        site(exo_sites[child], f"{name}_socket", (misalignment_m + post_m) * n_child - strap[child], n_child)
    # Rest lengths at the nominal pose (all joints 0), written out: MuJoCo's default (-1) would take
    # them at the joints' spring references (MCP at 33 deg), which would preload the springs.
    # With ``spring_rest_flexion`` > 0 they are at rest in that share of the flexed pose (fitted on a draft).
    rest = {"k3": post_m, "k2": post_m, "k1": post_m, "k4": k4_axial_m}
    rest.update(fitted.spring_rest_m)
    for name in SPRINGS:
        start = springs[name][0] if name in springs else "k4_base"
        tendons.append(f'<spatial name="{name}" stiffness="{A.HEALTHY_SPRINGS_N_PER_M[name]:g}" '
                       f'springlength="{rest[name]:.7g}" class="spring">'
                       f'<site site="{start}"/><site site="{name}_socket"/></spatial>')

    # Exotendons: origin on the base (the actuators), then over each crossed joint's pulley between a guide
    # before and a guide after it: ``radius + GUIDE_CLEARANCE`` from the joint, or the middle of a
    # phalanx that lies between two crossed joints (one guide serves both). Positions are measured in
    # the distal segment's frame (frames are parallel at q = 0).
    h = A.EXOTENDON_GUIDE_HEIGHT_M
    clearance = A.EXOTENDON_GUIDE_CLEARANCE_M
    on_links = design.topology == "strapped"

    def guide_list(seg):
        return exo_sites[seg] if on_links else cuff_sites[seg]

    def guide_origin(seg):
        return strap[seg] if on_links else np.zeros(3)
    parent_of = {"proxph": "secondmc", "midph": "proxph", "distph": "midph"}
    paths = {}
    for tendon, pulleys in A.EXOTENDON_PULLEYS_M.items():
        side = -A.EXOTENDON_SIDE[tendon]        # +1: dorsal (n direction), -1: palmar
        origin = o_mcp - 0.06 * u1 + side * h * n1
        sites["secondmc"].append(f'<site name="{tendon}_origin" pos="{_v(origin)}" class="exo_pt"/>')
        elements = [f'<site site="{tendon}_origin"/>']
        crossed = list(pulleys)
        for k, (seg, radius) in enumerate(pulleys.items()):
            radius = radius * design.pulley_scale
            u, n, o = geo.long_axis[seg], geo.dorsal[seg], geo.joint_pos[seg]
            parent = parent_of[seg]
            if k == 0:
                pos = o - (radius + clearance) * u + side * h * n
                if parent == "secondmc":
                    sites["secondmc"].append(f'<site name="{tendon}_{seg}_in" pos="{_v(pos)}" class="exo_pt"/>')
                else:
                    guide_list(parent).append(f'<site name="{tendon}_{seg}_in" pos="{_v(pos - guide_origin(parent))}" class="exo_pt"/>')
                elements.append(f'<site site="{tendon}_{seg}_in"/>')
            wrap_geoms[parent].append(
                f'<geom name="{tendon}_pulley_{seg}" type="cylinder" size="{radius:.6g} 0.004" pos="{_v(o)}" '
                f'quat="{_v(_quat_z_to(geo.axis[seg]))}" class="wrap"/>')
            sites[parent].append(f'<site name="{tendon}_pulley_{seg}_side" pos="{_v(o + side * (radius + 0.003) * n)}" class="wrapside"/>')
            last = k + 1 == len(crossed)
            along = (radius + clearance) if last else 0.5 * geo.length[seg]
            guide_list(seg).append(f'<site name="{tendon}_{seg}_out" pos="{_v(along * u + side * h * n - guide_origin(seg))}" class="exo_pt"/>')
            elements += [f'<geom geom="{tendon}_pulley_{seg}" sidesite="{tendon}_pulley_{seg}_side"/>',
                         f'<site site="{tendon}_{seg}_out"/>']
        paths[tendon] = "\n      ".join(elements)

    c, w = design.exotendon_range_centre, A.EXOTENDON_OPERATING_WIDTH
    r0, r1 = c - 0.5 * w, c + 0.5 * w
    for name in EXOTENDONS:
        tendons.append(f'<spatial name="{name}_path" class="exotendon_path">\n      {paths[name]}\n    </spatial>')
        lr = fitted.length_range_m.get(name, (0.05, 0.10))
        # A musculotendon actuator (MuJoCo's muscle gain and activation dynamics): without passive force
        # where exotendon_fpmax = 0, else MuJoCo's muscle passive curve (a stretched cable's pretension).
        gain = [r0, r1, design.exotendon_f0_N, 1.0, A.MUSCLE_LMIN, A.MUSCLE_LMAX, A.EXOTENDON_VMAX, 1.0, 1.0]
        bias_prm = gain[:7] + [design.exotendon_fpmax, 1.0]    # fpmax is used by the passive (bias) term only
        bias = (f'biastype="muscle" biasprm="{_v(bias_prm)}"' if design.exotendon_fpmax > 0 else 'biastype="none"')
        actuators.append(
            f'<general name="{name}" tendon="{name}_path" dyntype="muscle" gaintype="muscle" {bias} '
            f'dynprm="{A.EXOTENDON_TAU_S} {A.EXOTENDON_TAU_S} 0" gainprm="{_v(gain)}" lengthrange="{_v(lr)}" '
            f'ctrlrange="0 1"/>')


def _exo_body_xml(seg, geo, design: A.Design, exo_sites, cuff_sites, indent):
    u, n, length = geo.long_axis[seg], geo.dorsal[seg], geo.length[seg]
    strap = 0.5 * length * u
    link_len = 0.9 * length
    cuff = f"cuff_{seg}"
    link = f"exo_{seg}_link"
    lines = [f'{indent}<body name="{cuff}">',
             f'{indent}  {_rod_inertial(A.CUFF_MASS_KG[seg], length, u, strap)}',
             f'{indent}  <geom type="box" size="0.009 {0.25 * length:.4g} 0.0015" pos="{_v(strap + 0.0095 * n)}" class="exo" rgba="0.5 0.5 0.55 0.6"/>']
    lines += [f"{indent}  {s}" for s in cuff_sites]
    lines += [f"{indent}</body>", f'{indent}<body name="{link}" pos="{_v(strap)}">']
    if design.topology == "rocking":
        lines.append(f'{indent}  <joint name="{EXO_JOINTS[seg]}" type="hinge" axis="{_v(geo.axis[seg])}" '
                     f'damping="{design.strap_damping:g}"/>')
    lines += [f'{indent}  {_rod_inertial(A.EXO_LINK_MASS_KG[seg], link_len, u, np.zeros(3))}',
              f'{indent}  <geom type="capsule" fromto="{_v(-0.5 * link_len * u + 0.012 * n)} {_v(0.5 * link_len * u + 0.012 * n)}" size="0.0015" class="exo"/>']
    lines += [f"{indent}  {s}" for s in exo_sites]
    lines.append(f"{indent}</body>")
    return lines


def _sample_lengths(model: mujoco.MjModel, names: list[str], n: int = 9) -> dict[str, np.ndarray]:
    """Tendon lengths over a grid of the finger's joint ranges (exo joints at 0)."""
    data = mujoco.MjData(model)
    ranges = [model.jnt_range[model.joint(j.name).id] for j in A.FINGER_JOINTS]
    ids = [model.tendon(f"{nm}_path").id for nm in names]
    grids = [np.linspace(lo, hi, n) for lo, hi in ranges]
    out = {nm: [] for nm in names}
    for q in itertools.product(*grids):
        for joint, value in zip(A.FINGER_JOINTS, q):
            data.qpos[model.jnt_qposadr[model.joint(joint.name).id]] = value
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        for nm, tid in zip(names, ids):
            out[nm].append(data.ten_length[tid])
    return {nm: np.array(v) for nm, v in out.items()}


def _length_at(model: mujoco.MjModel, name: str, posture_deg: dict[str, float], suffix: str = "_path") -> float:
    data = mujoco.MjData(model)
    for joint, value in posture_deg.items():
        data.qpos[model.jnt_qposadr[model.joint(joint).id]] = np.deg2rad(value)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_tendon(model, data)
    return float(data.ten_length[model.tendon(f"{name}{suffix}").id])


def fit_model_values(geo: Geometry, design: A.Design) -> Fitted:
    """Forearm-site distances and length ranges, from a first pass of the model (see module doc)."""
    fitted = Fitted()
    # The forearm sites are fitted at the wrist's neutral posture; the design's wrist angle then moves them.
    neutral = design.with_values(wrist_flexion_deg=0.0)
    draft = mujoco.MjModel.from_xml_string(_mjcf(geo, fitted, True, neutral))
    for spec in A.MUSCLES:
        target = 0.5 * sum(spec.mh_length_range_m)
        fitted.forearm_distance_m[spec.name] = target - _length_at(draft, spec.name, A.MID_POSTURE_DEG)
    draft = mujoco.MjModel.from_xml_string(_mjcf(geo, fitted, True, design))
    names = [m.name for m in A.MUSCLES] + list(EXOTENDONS)
    for name, lengths in _sample_lengths(draft, names).items():
        fitted.length_range_m[name] = (float(lengths.min()), float(lengths.max()))
    if design.spring_rest_flexion > 0.0:
        pose = {j: design.spring_rest_flexion * a for j, a in A.FLEXED_POSE_DEG.items()}
        for name in SPRINGS:
            fitted.spring_rest_m[name] = _length_at(draft, name, pose, suffix="")
    return fitted


def relaxed_posture_deg(model: mujoco.MjModel, gravity: bool, seconds: float = 6.0) -> dict[str, float]:
    """Finger joint angles at rest with all actuators off (passive joints and muscles only)."""
    saved = model.opt.gravity.copy()
    if not gravity:
        model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    model.opt.gravity[:] = saved
    return {j.name: float(np.rad2deg(data.qpos[model.jnt_qposadr[model.joint(j.name).id]])) for j in A.FINGER_JOINTS}


def fit_mcp_springref(geo: Geometry, fitted: Fitted, design: A.Design) -> float:
    """MCP joint spring reference such that the relaxed finger (joint springs + passive muscle forces,
    no gravity) rests at the measured passive equilibrium [YA] 33.2 deg: the measurement is of the
    whole finger's passive moment, so the joint's own reference is what remains after the muscles'. The
    measurement is taken with the wrist neutral ([ASSUMED]: [YA] gives no wrist posture), so the fit is
    too: a design's wrist posture then flexes or extends the relaxed finger (tenodesis)."""
    target = A.MCP_SPRINGREF_DEG
    fitted.mcp_springref_deg = target
    neutral = design.with_values(wrist_flexion_deg=0.0)
    for _ in range(6):
        model = mujoco.MjModel.from_xml_string(_mjcf(geo, fitted, False, neutral))
        error = relaxed_posture_deg(model, gravity=False)["mcp"] - target
        if abs(error) < 0.05:
            break
        fitted.mcp_springref_deg -= error
    return fitted.mcp_springref_deg


def exo_model_text(design: A.Design) -> str:
    """The finger + exoskeleton MJCF of ``design`` (every fit of this module redone for it)."""
    geo = finger_geometry()
    fitted = fit_model_values(geo, design)
    fit_mcp_springref(geo, fitted, design)
    return _mjcf(geo, fitted, True, design)


def finger_model_text(design: A.Design) -> str:
    """The finger alone (no exoskeleton) of ``design``, every fit of this module redone for it: what
    ``models/finger.xml`` is for the default design."""
    geo = finger_geometry()
    fitted = fit_model_values(geo, design)
    fit_mcp_springref(geo, fitted, design)
    return _mjcf(geo, fitted, False, design)


def model_file_name(topology: str) -> str:
    """``finger_exo.xml`` for the default topology, ``finger_exo_<topology>.xml`` for the others."""
    return "finger_exo.xml" if topology == A.DEFAULT_TOPOLOGY else f"finger_exo_{topology}.xml"


def model_texts(calibrated: bool = True) -> dict[str, str]:
    """Every shipped model: the finger alone, and finger + exoskeleton for each topology, each with its
    [CAL] values (``anatomy.design_for``; ``calibrated=False``: the priors)."""
    geo = finger_geometry()
    default = A.design_for(A.DEFAULT_TOPOLOGY, calibrated)
    fitted = fit_model_values(geo, default)
    fit_mcp_springref(geo, fitted, default)
    texts = {"finger.xml": _mjcf(geo, fitted, False, default)}
    for topology in A.TOPOLOGIES:
        texts[model_file_name(topology)] = exo_model_text(A.design_for(topology, calibrated))
    return texts


def write_models(folder: Path, calibrated: bool = True) -> list[Path]:
    texts = model_texts(calibrated)
    with committed_folder(folder, "build-models") as folder:     # only its own files: models/ holds others
        return [final_path(write_text(folder / name, text)) for name, text in texts.items()]
