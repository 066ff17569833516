"""Parameter tables of the index finger and the exoskeleton, each value with its source.

Source tags (each source, and what it provides, in ``docs/model_sources.md``; "sources §N" is its section N):
[HZ] Holzbaur, Murray & Delp 2005; [MoBL] Saul et al. 2015; [MH] MyoSuite MyoHand;
[WU] Wu et al. 2008 (AnyBody AMMR); [PMC7775510] MCP stiffness of healthy index fingers;
[YA] "Stiffness in the metacarpo-phalangeal joints of young adults" (passive equilibrium);
[MCP-CALC] values derived in this module from the rows above (the derivation is the code);
[ASSUMED] engineering assumptions with no source (listed in models/README.md).
[CALC] sampled here from a source model with mujoco; [CAL] calibrated values (calibration_paper.json).

Frames are Holzbaur's body frames: x lateral (≈ flexion axis), y along the finger (distal is -y),
z dorsal. Lengths in metres, masses in kg, angles in degrees where the name says so.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from fingerexo_cli.names import FINGER_JOINTS as FINGER_JOINT_NAMES


# Operating posture [ASSUMED]: the middle of the finger's working span (MCP 0-90, PIP 0-120, DIP 0-90 deg
# by [HZ] §1.5, halved), where the generator fits the forearm-side path offsets and the moment-arm fit
# keeps fibre lengths.
MID_POSTURE_DEG = {"mcp": 45.0, "pip": 60.0, "dip": 45.0}


# --- Joints [HZ] §1.5: location in parent frame (m), axis in parent frame, range (deg) -------------
@dataclass(frozen=True)
class JointSpec:
    name: str
    parent: str
    child: str
    pos_m: tuple[float, float, float]
    axis: tuple[float, float, float]
    range_deg: tuple[float, float]


FINGER_JOINTS: tuple[JointSpec, ...] = (
    JointSpec("mcp", "secondmc", "proxph", (0.003501, -0.028243, 0.00362),
              (0.997506, -0.039496, 0.058494), (-50.0, 90.0)),          # [HZ] 2MCP flexion
    JointSpec("pip", "proxph", "midph", (0.007517, -0.041273, 0.007326),
              (0.960345, 0.040998, -0.275784), (0.0, 120.0)),           # [HZ] 2PIP
    JointSpec("dip", "midph", "distph", (0.003333, -0.024888, 0.00122),
              (0.978977, 0.076906, -0.188915), (0.0, 90.0)),            # [HZ] 2DIP
)

# Range ends [ASSUMED sizing of MuJoCo's soft joint limit]. A finger joint's range end is a stiff passive
# moment of capsule and ligaments (OpenSim models it as a CoordinateLimitForce; sources, "Plausibility
# references"), not a give-way stop. MuJoCo's limit is a soft constraint whose stiffness is set in
# acceleration space: at impedance d, time constant tc and damping ratio zeta a torque tau held at the
# stop sinks it by r = tau (1 - d) (tc zeta)^2 / (I d) (MuJoCo documentation, "Computation: soft
# constraints"), i.e. a torsional stiffness K = I d / ((1 - d) (tc zeta)^2). With MuJoCo's defaults (tc =
# 0.02 s, d <= 0.95) that is 0.03 N m/rad at DIP (I = 5.7e-7 kg m^2): the cables' pretension pushed DIP
# 60 deg past its range. Here: tc = 2 ms, twice the 1 ms time step (MuJoCo's lowest stable value),
# zeta = 2 (an overdamped stop that does not chatter), d up to 0.9999 (MuJoCo's largest impedance), giving
# K = I x 6.25e8: ~360 N m/rad at DIP, ~4000 at PIP, ~35000 at MCP; a flexor torque of 1 N m is held
# within 0.2 deg of the range end.
JOINT_LIMIT_SOLREF = (0.002, 2.0)                  # timeconst s, damping ratio
JOINT_LIMIT_SOLIMP = (0.99, 0.9999, 0.001, 0.5, 2.0)  # dmin, dmax, width rad, midpoint, power
# Joint armature [ASSUMED, numerical]: the phalanges' own inertia (1e-7..1e-5 kg m^2, [WU]) at a 1 ms step
# makes the finger at its stops under full flexor excitation chatter at 100-200 rad/s (stops that hold
# 0.1 deg statically swing 13-19 deg past the range). An armature on every finger joint removes it:
# ``benchmarks/bench_limits.py`` steps every shipped model to full excitation with armatures of 0 to
# 1e-4 kg m^2 (the joint damping sized with each, below); from 2e-6 up each settles within 0.05 deg of
# its stops, and the abrupt step's overshoot falls to <= 5 deg from 1e-5, the value here: 1/10 of
# MyoHand's 1e-4 [MH] (sources §1.5). Its torque in the paper's motions is negligible: 1e-5 x
# (2 pi 0.25 Hz)^2 x 0.65 rad = 1.6e-5 N m at the healthy trial's peak acceleration.
JOINT_ARMATURE_KGM2 = 1.0e-5

# Distal phalanx length [WU] (An 1983) along the fingertip direction of [MH] (0.002, -0.018, 0).
DISTAL_LENGTH_M = 0.0197
FINGERTIP_DIRECTION = (0.002, -0.018, 0.0)


# --- Segment inertia [WU] §1.6: mass (kg), principal inertia (kg m^2): long axis first -------------
@dataclass(frozen=True)
class SegmentInertia:
    mass_kg: float
    inertia_long: float
    inertia_perp1: float
    inertia_perp2: float


SEGMENT_INERTIA = {
    "proxph": SegmentInertia(0.0155, 6.48e-7, 2.86e-6, 2.83e-6),   # [WU]
    "midph": SegmentInertia(0.00679, 2.32e-7, 4.84e-7, 4.51e-7),   # [WU]
    "distph": SegmentInertia(0.00391, 1.04e-7, 1.90e-7, 1.70e-7),  # [WU]
}


# --- Passive joint properties (paper §3.1: linear rotational spring and damper) ---------------------
MCP_STIFFNESS_NM_PER_RAD = float(np.mean([0.033, 0.038, 0.047, 0.039]))  # [PMC7775510] mean, n = 4
MCP_SPRINGREF_DEG = 33.2            # [YA] mean passive equilibrium, 55 young adults (16-44 deg); the
                                    # joint's own reference is fitted so the whole finger rests there
PIP_DIP_SPRINGREF_DEG = 0.0         # [ASSUMED] no source for PIP/DIP passive equilibrium
DAMPING_RATIO = 0.5                 # [ASSUMED] sources §2 estimate zeta = 0.3-1
# Moment arms used to scale MCP stiffness to PIP/DIP (sources §2 suggestion, [ASSUMED]):
# mean flexor moment arm over 0-90 deg of the Holzbaur rebuild (sources §3.2 CSV), mm.
FLEXOR_MOMENT_ARM_MM = {"mcp": 9.6, "pip": 5.9, "dip": 4.7}
# Joint inertia of the extended finger about each joint [MCP-CALC, sources §1.6 CALC row], kg m^2
JOINT_INERTIA_KGM2 = {"mcp": 5.6e-5, "pip": 6.4e-6, "dip": 5.7e-7}


def passive_joint_table(pip_dip_stiffness_scale: float = 1.0, damping_ratio: float = DAMPING_RATIO,
                        armature_kgm2: float = JOINT_ARMATURE_KGM2,
                        pip_dip_springref_deg: float = PIP_DIP_SPRINGREF_DEG) -> dict[str, dict[str, float]]:
    """Linear passive stiffness K (N m/rad), damping B (N m s/rad) and spring reference (deg).

    K_MCP is measured [PMC7775510]; K_PIP, K_DIP = K_MCP (r_j / r_MCP)^2 with r the mean flexor moment
    arm ([ASSUMED] scaling, sources §2); B = 2 zeta sqrt(K I) with I the joint inertia of the extended
    finger plus the joint's armature (so that the armature leaves the damping ratio as sourced) and
    zeta = 0.5 ([ASSUMED], sources §2 gives B_MCP ~ 0.8e-3 to 3.3e-3).
    """
    table = {}
    for joint in FINGER_JOINT_NAMES:
        ratio = FLEXOR_MOMENT_ARM_MM[joint] / FLEXOR_MOMENT_ARM_MM["mcp"]
        stiffness = MCP_STIFFNESS_NM_PER_RAD * ratio**2 * (pip_dip_stiffness_scale if joint != "mcp" else 1.0)
        damping = 2.0 * damping_ratio * np.sqrt(stiffness * (JOINT_INERTIA_KGM2[joint] + armature_kgm2))
        springref = MCP_SPRINGREF_DEG if joint == "mcp" else pip_dip_springref_deg
        table[joint] = {"stiffness": stiffness, "damping": damping, "springref_deg": springref}
    return table


# --- Muscles [HZ] §1.1 ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class MuscleSpec:
    name: str
    f0_hz_n: float          # [HZ] max isometric force
    f0_mobl_n: float        # [MoBL] max isometric force
    l_opt_m: float          # [HZ] = [MoBL] optimal fibre length
    l_slack_hz_m: float     # [HZ] tendon slack length
    l_slack_mobl_m: float   # [MoBL] tendon slack length
    pennation_deg: float    # [HZ] .msl
    mh_length_range_m: tuple[float, float]  # [MH] actuator lengthrange (full arm, wrist included)


MUSCLES: tuple[MuscleSpec, ...] = (
    MuscleSpec("FDSI", 61.24, 162.5, 0.0835, 0.2750, 0.2750, 6.0, (0.33015, 0.39233)),
    MuscleSpec("FDPI", 68.27, 197.3, 0.0749, 0.2935, 0.3015, 7.0, (0.33695, 0.40261)),
    MuscleSpec("EDCI", 18.26, 48.8, 0.0700, 0.3220, 0.3650, 3.0, (0.39591, 0.45548)),
    MuscleSpec("EIP", 21.70, 47.3, 0.0589, 0.1860, 0.2100, 6.0, (0.24581, 0.29105)),
)
# Musculotendon length change with wrist flexion (+) / extension (-), mm, fingers straight: MyoHand's
# `flexion` joint (its range, +-45 deg) [MH], sampled here [CALC]. Wrist extension stretches the flexors.
WRIST_ANGLES_DEG = (-45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0)
WRIST_LENGTH_CHANGE_MM = {
    "FDSI": (8.75, 6.18, 3.29, 0.0, -4.31, -9.78, -16.26),     # [MH] FDS2
    "FDPI": (6.81, 4.78, 2.56, 0.0, -3.63, -8.38, -14.11),     # [MH] FDP2
    "EDCI": (-16.36, -10.52, -4.93, 0.0, 4.17, 7.65, 10.42),   # [MH] EDC2
    "EIP": (-11.72, -7.44, -3.53, 0.0, 3.16, 5.97, 8.48),      # [MH] EIP
}


FLEXED_POSE_DEG = {"mcp": 60.0, "pip": 75.0, "dip": 50.0}   # paper Eq. (1) peak of the healthy trial (§3.2)


def wrist_length_change_m(muscle: str, wrist_flexion_deg: float) -> float:
    """Musculotendon length change of ``muscle`` at a wrist angle (linear between the [MH] samples)."""
    return 1e-3 * float(np.interp(wrist_flexion_deg, WRIST_ANGLES_DEG, WRIST_LENGTH_CHANGE_MM[muscle]))


EXTENSORS = ("EDCI", "EIP")

# MuJoCo muscle-curve parameters (sources §6 guidance; each value's origin in the comment)
MUSCLE_LMIN = 0.40      # [HZ] active force-length spline reaches 0 at 0.4035 l_opt
MUSCLE_LMAX = 1.62      # [HZ] ... and at 1.619 l_opt
MUSCLE_VMAX = 10.0      # [MoBL] Thelen block vmax = 10 l_opt/s (sources §1.2, flagged inferred)
MUSCLE_FVMAX = 1.8      # [MoBL] Thelen block Flen = 1.8 (eccentric force plateau)
MUSCLE_TAU_ACT_S = 0.015    # [MoBL] Thelen block activation time constant
MUSCLE_TAU_DEACT_S = 0.050  # [MoBL] Thelen block deactivation time constant
# [HZ] passive force-length points (l / l_opt, F / F0) used to fit MuJoCo's fpmax: those within the
# muscles' operating range over the finger's joint ranges (normalised length <= 1.35, models/README.md).
HZ_PASSIVE_CURVE = ((1.15, 0.0), (1.25, 0.035), (1.35, 0.12))


def mujoco_passive_curve(norm_length: np.ndarray, fpmax: float, lmax: float = MUSCLE_LMAX) -> np.ndarray:
    """MuJoCo's muscle passive force (fraction of F0): half-quadratic from L = 1 to b = (1 + lmax)/2,
    linear beyond (MuJoCo documentation, 'Muscles')."""
    norm_length = np.asarray(norm_length, dtype=float)
    b = 0.5 * (1.0 + lmax)
    x = (norm_length - 1.0) / (b - 1.0)
    return np.where(norm_length <= 1.0, 0.0,
                    np.where(norm_length <= b, fpmax * 0.5 * x**2, fpmax * (0.5 + (norm_length - b) / (b - 1.0))))


def fit_fpmax() -> float:
    """Least-squares fpmax of MuJoCo's passive curve against the [HZ] points (linear in fpmax)."""
    points = np.array(HZ_PASSIVE_CURVE)
    basis = mujoco_passive_curve(points[:, 0], 1.0)
    return float(basis @ points[:, 1] / (basis @ basis))


# --- Exoskeleton and the finger's unpublished values ------------------------------------------------
# The paper (§3.1) gives the springs' stiffness (§4.2.4) but no geometry, masses, actuator sizes or PIP/DIP
# passive values. Each is a field of :class:`Design` with its prior ([ASSUMED], the value before any
# calibration) and physical bounds (``DESIGN_BOUNDS``). ``fingerexo calibrate configs/calibrate_paper.yaml``
# fits the fields it lists to the paper's healthy-trial numbers only (§4.3: mean muscle force 8.28 N, mean
# exotendon force 19.04 N, mean muscle excitation 0.05); its result is ``calibration_paper.json`` beside
# this module ([CAL]), which the generator applies on top of the priors.
TOPOLOGIES = ("strapped", "rocking")
HEALTHY_SPRINGS_N_PER_M = {"k1": 275.0, "k2": 325.0, "k3": 550.0, "k4": 650.0}  # paper §4.2.4
EXO_LINK_MASS_KG = {"proxph": 0.004, "midph": 0.003, "distph": 0.002}   # [ASSUMED] printed links
CUFF_MASS_KG = {"proxph": 0.003, "midph": 0.002, "distph": 0.002}       # [ASSUMED] straps + guides
# Exotendon routing [ASSUMED, sized]: each exotendon runs over a pulley (cylinder) centred on every
# finger joint it crosses, so its moment arm is the pulley radius (a bowstringing flexor cable, whose
# moment arm grows with flexion, makes the relaxed finger mechanically unstable). Holding the relaxed
# finger straight takes mostly MCP extension (stretched flexors, MCP spring reference at 33 deg), so:
# TFP flexes MCP alone, TFD flexes PIP/DIP with a small MCP pulley, TE extends all three with pulleys
# that shrink distally. Radii in m (times ``Design.pulley_scale``), the side: +1 flexion (palmar),
# -1 extension (dorsal).
EXOTENDON_PULLEYS_M = {
    "TFD": {"proxph": 0.005, "midph": 0.011, "distph": 0.011},
    "TFP": {"proxph": 0.011},
    "TE": {"proxph": 0.012, "midph": 0.006, "distph": 0.004},
}
EXOTENDON_SIDE = {"TFD": 1.0, "TFP": 1.0, "TE": -1.0}
EXOTENDON_GUIDE_HEIGHT_M = 0.002   # [ASSUMED] guides beside the phalanx, 2 mm off the bone axis
EXOTENDON_GUIDE_CLEARANCE_M = 0.005  # [ASSUMED] guide distance from a pulley's rim along the phalanx
EXOTENDON_OPERATING_WIDTH = 0.5    # [ASSUMED] span of normalised length over the finger's ROM
EXOTENDON_TAU_S = 0.010        # [ASSUMED] actuator force rise/fall time constant
EXOTENDON_VMAX = 100.0         # [ASSUMED] flat force-velocity (paper §3.1: not needed at rehab speeds)


@dataclass(frozen=True)
class Design:
    """Values the paper does not publish, with their priors ([ASSUMED]).

    topology: ``strapped`` -- the exo links are fixed to the straps on the phalanges (the paper's
      "rigidly attached", §3.1), the springs span the exoskeleton's misaligned hinges so finger flexion
      stretches them and their forces reach the phalanges through the links, and the exotendons run in
      guides on the links; ``rocking`` -- each exo link rocks on a free strap hinge at mid-phalanx (its
      angle is a degree of freedom, tracked at 0 with w_exo, Eq. 3) and the exotendons run in guides on
      cuffs strapped to the phalanges.
    misalignment_mm: dorsal offset of each exo hinge from the anatomical joint axis.
    spring_post_mm: k1-k3 run from the offset hinge point to a socket this far dorsal on the distal link.
    k4_axial_mm: k4's socket lies this far along the proximal link (farther from MCP than k3's).
    exotendon_f0_N: the linear actuators' force at normalised length 1 (MuJoCo muscle ``force``).
    exotendon_fpmax: passive force of the exotendon musculotendon units at their longest (fraction of F0;
      MuJoCo's passive curve); 0 makes them pure actuators. The paper models the exotendons "as muscles"
      (§3.1), whose stretched fibres pull passively: an antagonistic cable pretension.
    exotendon_range_centre: the middle of the exotendons' normalised length over the finger's ROM (the
      paper chose "optimal fiber lengths" so they produce a wide range of forces, §3.1).
    pulley_scale: every exotendon pulley radius times this.
    pip_dip_stiffness_scale: K_PIP, K_DIP times this (the prior scales K_MCP by moment arm squared).
    pip_dip_springref_deg: the PIP and DIP joint springs' reference angle (the prior: 0, no source for
      their passive equilibrium; a relaxed finger rests with PIP the most flexed joint, Lee & Jung 2014).
    damping_ratio: zeta of every finger joint, B = 2 zeta sqrt(K I).
    muscle_f0_scale: the four muscles' F0 times this, from Holzbaur 2005's forces (1: PCSA x 45 N/cm^2, the
      paper's model) up to MoBL-ARMS's (Saul et al. 2015, 2.4-2.9x): the two sources disagree (sources §7.4).
    spring_rest_flexion: the springs are at their rest length in this fraction of the paper's flexed pose
      (MCP 60, PIP 75, DIP 50 deg; 0: the finger straight): where the device is put on unloaded.
    tendon_slack_blend: tendon slack lengths between MoBL-ARMS's (0, whose paths the forearm sites match) and
      Holzbaur 2005's (1, the paper's model; shorter for FDPI, EDCI, EIP), l_s = l_MoBL + blend (l_HZ - l_MoBL).
    wrist_flexion_deg: the wrist posture the isolated finger is held in (the paper does not give it):
      stretches or slackens the extrinsic muscles by the [MH] length changes (``WRIST_LENGTH_CHANGE_MM``).
    strap_damping: N m s/rad, damping of the rocking strap hinge (``rocking`` only).
    """

    topology: str = "strapped"
    misalignment_mm: float = 5.0
    spring_post_mm: float = 6.0
    k4_axial_mm: float = 15.0
    k4_lateral_mm: float = 5.0
    exotendon_f0_N: float = 60.0
    exotendon_fpmax: float = 0.0
    exotendon_range_centre: float = 1.0
    pulley_scale: float = 1.0
    pip_dip_stiffness_scale: float = 1.0
    pip_dip_springref_deg: float = PIP_DIP_SPRINGREF_DEG
    damping_ratio: float = DAMPING_RATIO
    strap_damping: float = 1.0e-4
    muscle_f0_scale: float = 1.0
    wrist_flexion_deg: float = 0.0
    tendon_slack_blend: float = 0.0
    spring_rest_flexion: float = 0.0

    def __post_init__(self):
        if self.topology not in TOPOLOGIES:
            raise ValueError(f"topology {self.topology!r} is not one of {', '.join(TOPOLOGIES)}")

    def with_values(self, **values) -> "Design":
        return replace(self, **values)

    def as_dict(self) -> dict:
        return asdict(self)


# Physical bounds of each calibratable field (a calibration may not leave them) and why.
DESIGN_BOUNDS: dict[str, tuple[float, float, str]] = {
    "misalignment_mm": (0.0, 10.0, "a hinge on the finger's dorsum, within a phalanx's half-thickness + strap"),
    "spring_post_mm": (3.0, 15.0, "a post that fits between the link and the strap"),
    "k4_axial_mm": (8.0, 30.0, "within the proximal link's length (43 mm)"),
    "k4_lateral_mm": (2.0, 10.0, "beside k3 on the base, within the finger's width"),
    "exotendon_f0_N": (10.0, 200.0, "small linear actuators / series-elastic cable drives"),
    "exotendon_fpmax": (0.0, 1.3, "0: no pretension; 1.3: MuJoCo's muscle default"),
    "exotendon_range_centre": (0.8, 1.3, "the range stays on MuJoCo's active curve (lmin 0.4 .. lmax 1.62)"),
    "pulley_scale": (0.5, 1.5, "radii of 2-18 mm: guides that fit on a finger"),
    "pip_dip_stiffness_scale": (0.5, 4.0, "K_PIP up to ~1.5 K_MCP: no PIP/DIP data (sources §7.1)"),
    "pip_dip_springref_deg": (0.0, 45.0, "straight up to past the functional position's PIP 30 deg (sources, "
                                         "'Plausibility references')"),
    "damping_ratio": (0.3, 1.0, "sources §2 estimate zeta = 0.3-1"),
    "strap_damping": (1.0e-5, 1.0e-2, "soft tissue under a strap"),
    "muscle_f0_scale": (1.0, 2.65, "Holzbaur 2005 forces up to MoBL-ARMS (Saul 2015) forces"),
    "wrist_flexion_deg": (-45.0, 45.0, "MyoHand's wrist flexion range"),
    "spring_rest_flexion": (0.0, 1.0, "the device is donned somewhere between straight and fully flexed"),
    "tendon_slack_blend": (0.0, 1.0, "between the two published slack-length sets (MoBL-ARMS, Holzbaur 2005)"),
}
DEFAULT_TOPOLOGY = "strapped"
CALIBRATION_FILE = Path(__file__).with_name("calibration_paper.json")


def calibrated_values(topology: str) -> dict[str, float]:
    """[CAL] values of ``topology`` from ``calibration_paper.json`` (empty where none is recorded)."""
    if not CALIBRATION_FILE.is_file():
        return {}
    table = json.loads(CALIBRATION_FILE.read_text())
    return dict(table.get("topologies", {}).get(topology, {}).get("values", {}))


def design_for(topology: str = DEFAULT_TOPOLOGY, calibrated: bool = True) -> Design:
    """The priors with the [CAL] values of ``topology`` applied (``calibrated=False``: priors only)."""
    design = Design(topology=topology)
    return design.with_values(**calibrated_values(topology)) if calibrated else design
