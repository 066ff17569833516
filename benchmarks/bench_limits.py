"""Do the finger's range stops hold? Every shipped model, every standard hold of
:mod:`fingerexo_cli.model.plausibility` (relaxed; flexors, extensors, all four muscles stepped to full
excitation), at the shipped armature and at others, in one run.

    python benchmarks/bench_limits.py [--armature 0 2e-6 5e-6 1e-5 2e-5 1e-4]

Per model, armature and hold: the farthest any finger joint went past its range, deg, over the 3 s hold
(the abrupt step's transient) and over its last second (the posture it holds). Each armature comes with
the joint damping the generator would give it (``anatomy.passive_joint_table``: the damping ratio held
at the sourced 0.5), so each row is the model that armature would ship. The shipped armature is
``anatomy.JOINT_ARMATURE_KGM2``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
from rich.console import Console
from rich.table import Table

from fingerexo_cli.model import anatomy
from fingerexo_cli.model.plausibility import HOLDS, standard_holds
from fingerexo_cli.names import FINGER_JOINTS

MODELS = Path(__file__).resolve().parents[1] / "models"
SHIPPED = ("finger.xml", "finger_exo.xml", "finger_exo_rocking.xml")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--armature", type=float, nargs="+",
                        default=[0.0, 2e-6, 5e-6, anatomy.JOINT_ARMATURE_KGM2, 2e-5, 1e-4])
    args = parser.parse_args()
    table = Table(title="past the range, deg: whole hold / last second")
    for column in ("model", "armature kg m^2") + tuple(HOLDS):
        table.add_column(column)
    for name in SHIPPED:
        for armature in args.armature:
            model = mujoco.MjModel.from_xml_path(str(MODELS / name))
            design = anatomy.design_for("rocking" if "rocking" in name else anatomy.DEFAULT_TOPOLOGY)
            passive = anatomy.passive_joint_table(design.pip_dip_stiffness_scale, design.damping_ratio, armature)
            for joint in FINGER_JOINTS:
                dof = model.jnt_dofadr[model.joint(joint).id]
                model.dof_armature[dof] = armature
                model.dof_damping[dof] = passive[joint]["damping"]
            holds = standard_holds(model)
            shipped = " (shipped)" if armature == anatomy.JOINT_ARMATURE_KGM2 else ""
            table.add_row(name, f"{armature:g}{shipped}",
                          *(f"{h.past_range_deg.max():.1f} / {h.settled_past_range_deg.max():.2f}" for h in holds.values()))
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
