"""Every name the package offers as a choice, owned here and imported everywhere else.

The finger's joints, muscles and the device's exotendons and springs are those of the paper's model
(Agarwal et al. 2016, §3.1, Fig. 2); series modes and executor kinds are the package's own choices.
"""

from __future__ import annotations

from enum import StrEnum

FINGER_JOINTS = ("mcp", "pip", "dip")
EXO_JOINTS = ("exo_prox", "exo_mid", "exo_dist")
EXO_JOINT_OF = dict(zip(FINGER_JOINTS, EXO_JOINTS))          # finger joint -> exoskeleton joint beside it
EXO_JOINT_OF_PHALANX = dict(zip(("proxph", "midph", "distph"), EXO_JOINTS))   # strapped phalanx -> exo joint
MUSCLES = ("FDSI", "FDPI", "EDCI", "EIP")
FLEXORS = ("FDSI", "FDPI")
EXOTENDONS = ("TFD", "TFP", "TE")
SPRINGS = ("k1", "k2", "k3", "k4")


class TrialStatus(StrEnum):
    """How a trial ended: ok; reserve_limited (tracked, but the reserves did more than cmc.max_reserve_ratio
    of the work); residual_limited (a free-floating root held by residuals past cmc.max_residual_ratio); infeasible (a numerical end: QP, divergence, tracking error past the limit); error."""

    OK = "ok"
    RESERVE_LIMITED = "reserve_limited"
    RESIDUAL_LIMITED = "residual_limited"
    INFEASIBLE = "infeasible"
    ERROR = "error"


class SeriesMode(StrEnum):
    """Time series stored per case: none, decimated (every 10th sample), or full."""

    NONE = "none"
    DECIMATED = "decimated"
    FULL = "full"


class ExecutorKind(StrEnum):
    """Where cases run: one process, a local process pool, or a Dask cluster."""

    PROCESS = "process"
    SERIAL = "serial"
    DASK = "dask"
