"""Parameter tables of the index finger and the exoskeleton, each value with its source.

Source tags follow ``shared/facts/finger_model.md``:
[HZ] Holzbaur, Murray & Delp 2005; [MoBL] Saul et al. 2015; [MH] MyoSuite MyoHand;
[WU] Wu et al. 2008 (AnyBody AMMR); [PMC7775510] MCP stiffness of healthy index fingers;
[YA] "Stiffness in the metacarpo-phalangeal joints of young adults" (passive equilibrium);
[MCP-CALC] values derived in this module from the rows above (the derivation is the code);
[ASSUMED] engineering assumptions with no source (listed in models/README.md).

Frames are Holzbaur's body frames: x lateral (≈ flexion axis), y along the finger (distal is -y),
z dorsal. Lengths in metres, masses in kg, angles in degrees where the name says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
DAMPING_RATIO = 0.5                 # [ASSUMED] facts §2 estimate zeta = 0.3-1
# Moment arms used to scale MCP stiffness to PIP/DIP (facts §2 suggestion, [ASSUMED]):
# mean flexor moment arm over 0-90 deg of the Holzbaur rebuild (facts §3.2 CSV), mm.
FLEXOR_MOMENT_ARM_MM = {"mcp": 9.6, "pip": 5.9, "dip": 4.7}
# Joint inertia of the extended finger about each joint [MCP-CALC, facts §1.6 CALC row], kg m^2
JOINT_INERTIA_KGM2 = {"mcp": 5.6e-5, "pip": 6.4e-6, "dip": 5.7e-7}


def passive_joint_table() -> dict[str, dict[str, float]]:
    """Linear passive stiffness K (N m/rad), damping B (N m s/rad) and spring reference (deg).

    K_MCP is measured [PMC7775510]; K_PIP, K_DIP = K_MCP (r_j / r_MCP)^2 with r the mean flexor moment
    arm ([ASSUMED] scaling, facts §2); B = 2 zeta sqrt(K I) with I the joint inertia of the extended
    finger and zeta = 0.5 ([ASSUMED], facts §2 gives B_MCP ~ 0.8e-3 to 3.3e-3).
    """
    table = {}
    for joint in ("mcp", "pip", "dip"):
        ratio = FLEXOR_MOMENT_ARM_MM[joint] / FLEXOR_MOMENT_ARM_MM["mcp"]
        stiffness = MCP_STIFFNESS_NM_PER_RAD * ratio**2
        damping = 2.0 * DAMPING_RATIO * np.sqrt(stiffness * JOINT_INERTIA_KGM2[joint])
        springref = MCP_SPRINGREF_DEG if joint == "mcp" else PIP_DIP_SPRINGREF_DEG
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
FLEXORS = ("FDSI", "FDPI")
EXTENSORS = ("EDCI", "EIP")

# MuJoCo muscle-curve parameters (facts §6 guidance; each value's origin in the comment)
MUSCLE_LMIN = 0.40      # [HZ] active force-length spline reaches 0 at 0.4035 l_opt
MUSCLE_LMAX = 1.62      # [HZ] ... and at 1.619 l_opt
MUSCLE_VMAX = 10.0      # [MoBL] Thelen block vmax = 10 l_opt/s (facts §1.2, flagged inferred)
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


# --- Exoskeleton [ASSUMED] (paper §3.1 gives no numbers; masses are CAD-style estimates) ---------------
MISALIGNMENT_MM = 5.0          # [ASSUMED] dorsal offset of each exo hinge from the anatomical axis
SPRING_POST_M = 0.006          # [ASSUMED] k1-k3: hinge pin to the sprung socket on the distal link
K4_AXIAL_M = 0.015             # [ASSUMED] k4 runs 15 mm along the proximal link, farther from MCP
K4_LATERAL_M = 0.005           # [ASSUMED] k4 sits 5 mm lateral of k3 on the same (offset) hinge line
HEALTHY_SPRINGS_N_PER_M = {"k1": 275.0, "k2": 325.0, "k3": 550.0, "k4": 650.0}  # paper §4.2.4
EXO_LINK_MASS_KG = {"proxph": 0.004, "midph": 0.003, "distph": 0.002}   # [ASSUMED] printed links
CUFF_MASS_KG = {"proxph": 0.003, "midph": 0.002, "distph": 0.002}       # [ASSUMED] straps + guides
EXO_STRAP_DAMPING = 1.0e-4     # [ASSUMED] N m s/rad, soft tissue under the strap
EXOTENDON_F0_N = 60.0          # [ASSUMED] linear-actuator capacity (paper: forces of ~20 N needed)
# Exotendon routing [ASSUMED, sized]: each exotendon runs over a pulley (cylinder) centred on every
# finger joint it crosses, so its moment arm is the pulley radius (a bowstringing flexor cable, whose
# moment arm grows with flexion, makes the relaxed finger mechanically unstable). Holding the relaxed
# finger straight takes mostly MCP extension (stretched flexors, MCP spring reference at 33 deg), so:
# TFP flexes MCP alone, TFD flexes PIP/DIP with a small MCP pulley, TE extends all three with pulleys
# that shrink distally. Radii in m, +1 flexion side (palmar), -1 extension side (dorsal).
EXOTENDON_PULLEYS_M = {
    "TFD": {"proxph": 0.005, "midph": 0.011, "distph": 0.011},
    "TFP": {"proxph": 0.011},
    "TE": {"proxph": 0.012, "midph": 0.006, "distph": 0.004},
}
EXOTENDON_SIDE = {"TFD": 1.0, "TFP": 1.0, "TE": -1.0}
EXOTENDON_GUIDES_ON = "cuffs"      # [ASSUMED] guides on the cuffs; "links" puts them on the rocking exo links (the
                                   # healthy CMC then loses DIP at ~1.2 s: see the issue note)
EXOTENDON_GUIDE_HEIGHT_M = 0.002   # [ASSUMED] guides beside the phalanx, 2 mm off the bone axis
EXOTENDON_GUIDE_CLEARANCE_M = 0.005  # [ASSUMED] guide distance from a pulley's rim along the phalanx
EXOTENDON_OPERATING_RANGE = (0.75, 1.25)  # [ASSUMED] normalised length over the finger's ROM
EXOTENDON_TAU_S = 0.010        # [ASSUMED] actuator force rise/fall time constant
EXOTENDON_VMAX = 100.0         # [ASSUMED] flat force-velocity (paper §3.1: not needed at rehab speeds)
