"""Figures of the fidelity workflow (matplotlib, Agg): a moment-arm sweep, the data fits (paper Fig. 4),
model vs fitted moment arms before/after the optimisation (Fig. 6) and the muscle paths before/after
(Fig. 7, drawn in the flexion plane from MuJoCo's own path points)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from fingerexo_cli.io.store import save_figure  # noqa: E402

WRAP_GEOMS = (int(mujoco.mjtWrap.mjWRAP_CYLINDER), int(mujoco.mjtWrap.mjWRAP_SPHERE))


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 3)
    return math.ceil(n / cols), cols


def _save(fig, path: Path) -> Path:
    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


def plot_sweep(rows: list[dict], path: Path, title: str) -> Path:
    """One panel per joint: every tendon actuator's moment arm over the joint's range (exotendons dashed)."""
    joints = list(dict.fromkeys(r["joint"] for r in rows))
    nrows, ncols = _grid(len(joints))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.6 * nrows), squeeze=False)
    for ax, joint in zip(axes.flat, joints):
        names = list(dict.fromkeys(r["muscle"] for r in rows if r["joint"] == joint))
        for name in names:
            sel = [r for r in rows if r["joint"] == joint and r["muscle"] == name]
            kind = sel[0].get("kind", "muscle")
            ax.plot([r["angle_deg"] for r in sel], [r["moment_arm_mm"] for r in sel],
                    "--" if kind == "exotendon" else "-", label=f"{name} ({kind})" if kind == "exotendon" else name)
        ax.axhline(0, color="0.7", lw=0.8)
        ax.set_title(joint.upper())
        ax.set_xlabel("joint angle (deg)")
        ax.set_ylabel("moment arm (mm, + flexion)")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(joints):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_data_fits(curves: dict, fits: dict, checks: list, path: Path) -> Path:
    """Fig. 4: data, second-order fit, 95 % confidence and prediction bounds, single-value checks."""
    keys = list(curves)
    nrows, ncols = _grid(len(keys))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.6 * nrows), squeeze=False)
    for ax, key in zip(axes.flat, keys):
        curve, fit = curves[key], fits[key]
        theta = np.linspace(fit.angle_range_deg[0], fit.angle_range_deg[1], 100)
        ax.plot(curve.angles_deg, curve.moment_arms_mm, "ko", ms=4, label="data")
        ax.plot(theta, fit.predict(theta), "b-", label=f"fit (R² {fit.r2:.2f}, RMSE {fit.rmse_mm:.2f} mm)")
        for kind, style in (("confidence", "b--"), ("prediction", "b:")):
            lo, hi = fit.band(theta, kind)
            if np.all(np.isfinite(lo)):
                ax.plot(theta, lo, style, lw=0.8, label=f"95 % {kind} LB/UB")
                ax.plot(theta, hi, style, lw=0.8)
        for check in checks:
            if (check.muscle, check.joint) == key:
                ax.axhline(check.moment_arm_mm, color="r", lw=0.8, label=f"{check.source} (check)")
        span = np.ptp(curve.moment_arms_mm) or 1.0
        ax.set_ylim(min(curve.moment_arms_mm) - 1.5 * span, max(curve.moment_arms_mm) + 1.5 * span)
        ax.set_title(f"{key[0]} at {key[1].upper()}")
        ax.set_xlabel("joint angle (deg)")
        ax.set_ylabel("moment arm (mm)")
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    fig.tight_layout()
    return _save(fig, path)


def plot_before_after(blocks: list[dict], path: Path) -> Path:
    """Fig. 6: per (muscle, joint) the target r_exp, the data, and the model before and after."""
    nrows, ncols = _grid(len(blocks))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.6 * nrows), squeeze=False)
    for ax, b in zip(axes.flat, blocks):
        ax.plot(b["angles_deg"], b["target_mm"], "k-", lw=2, label="fitted data (target)")
        ax.plot(b["data_angles_deg"], b["data_mm"], "ko", ms=4, mfc="none", label="data")
        ax.plot(b["angles_deg"], b["model_before_mm"], "r--", label=f"model before ({b['rmse_before_mm']:.2f} mm)")
        ax.plot(b["angles_deg"], b["model_after_mm"], "b-", label=f"model after ({b['rmse_after_mm']:.2f} mm)")
        ax.set_title(f"{b['muscle']} at {b['joint'].upper()}")
        ax.set_xlabel("joint angle (deg)")
        ax.set_ylabel("moment arm (mm)")
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(blocks):]:
        ax.axis("off")
    fig.tight_layout()
    return _save(fig, path)


def _path_points(model: mujoco.MjModel, data: mujoco.MjData, tendon_id: int) -> np.ndarray:
    """MuJoCo's path points (sites and wrap tangent points), world frame; ``ten_wrapadr`` counts points
    while ``wrap_xpos`` is stored as (nwrap, 6)."""
    adr, num = int(data.ten_wrapadr[tendon_id]), int(data.ten_wrapnum[tendon_id])
    return np.array(data.wrap_xpos).reshape(-1, 3)[adr:adr + num]


def plot_paths(before: mujoco.MjModel, after: mujoco.MjModel, tendons: list[str], postures: list[dict[str, float]],
               path: Path) -> Path:
    """Fig. 7: the muscle paths (MuJoCo's path points incl. wrap tangent points) and wrap circles in the
    world x-z (flexion) plane, before (grey, dashed) and after (colour), at each posture."""
    fig, axes = plt.subplots(1, len(postures), figsize=(5.5 * len(postures), 4.4), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, posture in zip(axes.flat, postures):
        extent = []
        for model, style, alpha in ((before, "--", 0.6), (after, "-", 1.0)):
            data = mujoco.MjData(model)
            for joint, value in posture.items():
                data.qpos[model.jnt_qposadr[model.joint(joint).id]] = np.deg2rad(value)
            mujoco.mj_forward(model, data)
            bones = [data.xanchor[model.joint(j).id] for j in posture]
            if "fingertip" in {model.site(i).name for i in range(model.nsite)}:
                bones.append(data.site_xpos[model.site("fingertip").id])
            bones = np.array(bones)
            extent.append(bones)
            if model is after:
                ax.plot(bones[:, 0] * 1000, bones[:, 2] * 1000, "-o", color="0.75", lw=6, ms=4, zorder=0)
            for k, name in enumerate(tendons):
                t = model.tendon(name).id
                pts = _path_points(model, data, t)
                colour = "0.5" if model is before else colours[k % len(colours)]
                ax.plot(pts[:, 0] * 1000, pts[:, 2] * 1000, style, color=colour, alpha=alpha,
                        lw=1.2, label=f"{name} {'before' if model is before else 'after'}")
                start, count = int(model.tendon_adr[t]), int(model.tendon_num[t])
                for w in range(start, start + count):
                    if int(model.wrap_type[w]) in WRAP_GEOMS:
                        g = int(model.wrap_objid[w])
                        centre = data.geom_xpos[g] * 1000
                        ax.add_patch(plt.Circle((centre[0], centre[2]), model.geom_size[g, 0] * 1000, fill=False,
                                                ls=style, color=colour, alpha=0.5 * alpha, lw=0.8))
        box = np.vstack(extent) * 1000
        ax.set_xlim(box[:, 0].min() - 25, box[:, 0].max() + 10)
        ax.set_ylim(box[:, 2].min() - 25, box[:, 2].max() + 20)
        ax.set_aspect("equal")
        ax.set_title(", ".join(f"{j.upper()} {v:g}°" for j, v in posture.items()), fontsize=9)
        ax.set_xlabel("world x (mm, distal)")
        ax.set_ylabel("world z (mm, dorsal)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    axes.flat[-1].legend(unique.values(), unique.keys(), fontsize=6, loc="lower left")
    fig.tight_layout()
    return _save(fig, path)
