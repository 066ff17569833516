"""Library functions behind ``fingerexo moment-arms`` and ``fingerexo fit-moment-arms``.

``fit_moment_arms`` runs the paper's §3.3 in order:
1. read and check the reference data (:mod:`.data`), normalised by finger length where given;
2. fit a second-order polynomial per (muscle, joint) with R^2, RMSE and 95 % bands (:mod:`.polyfit`;
   Table 1, Fig. 4); single values (Ketchum 1978) are checks;
3. Eq. (2): move the muscles' path points and wrap cylinders within +-eps to match the fits
   (:mod:`.optimise`; Fig. 6);
4. write the optimised model through ``MjSpec`` (a new MJCF file), optionally shifting each changed
   muscle's ``lengthrange`` by its path-length change at the operating posture so the fibres work at
   the same normalised length there (the tendon slack length absorbs the change), and report.json
   with RMSE before/after, parameters, bounds and the conditioning of the problem; Fig. 7.
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from fingerexo_cli.errors import ModelError, SpecError
from fingerexo_cli.model.anatomy import MID_POSTURE_DEG
from fingerexo_cli.model.build import load_model, one_line
from fingerexo_cli.viz import moment_arm_plots as plots
from fingerexo_cli.config.fit import FitConfig, load_fit_config
from fingerexo_cli.workflows.fidelity.data import Curve, Point, check_against_model, read_csv, split_curves_and_checks
from fingerexo_cli.workflows.fidelity.moment_arms import (COLUMNS, DEFAULT_STEP_DEG, MomentArmEvaluator, TendonActuator,
                                                angle_grid, joint_range_deg,
                                                sweep, tendon_actuators)
from fingerexo_cli.workflows.fidelity.optimise import (PathProblem, Target, block_rmse, default_path_objects,
                                             make_parameters, path_elements, solve, write_back)
from fingerexo_cli.workflows.fidelity.polyfit import PolyFit, fit_polynomial
from fingerexo_cli.model.index import named
from fingerexo_cli.io.store import committed_folder, final_path, write_text

CHECK_SPAN_DEG = (0.0, 90.0)  # [ASSUMED] a blank-angle check is compared with the mean over 0-90 deg
AT_BOUND_MM = 0.01          # a parameter within 0.01 mm of its bound is reported "at_bound" (the barrier stays inside)




def rows_to_csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(COLUMNS) + ["kind"], lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: row[k] for k in list(COLUMNS) + ["kind"]})
    return buffer.getvalue()


def moment_arm_tables(model_path: Path, out: Path, joint: str | None = None,
                      step_deg: float = DEFAULT_STEP_DEG) -> list[Path]:
    """``fingerexo moment-arms``: every tendon actuator's moment arm about each joint it spans (or only
    ``joint``), swept over the joint's range with the others at 0 -> ``out``/moment_arms.csv (in the
    reference-data format, plus ``kind``) and ``out``/moment_arms.png."""
    model = load_model(model_path)
    if step_deg <= 0:
        raise SpecError(f"--step {step_deg}: must be positive (degrees)")
    rows = sweep(model, [joint] if joint else None, step_deg, source=f"model:{Path(model_path).name}")
    with committed_folder(out, "moment-arms") as out:
        csv_path = write_text(out / "moment_arms.csv", rows_to_csv(rows))
        png_path = plots.plot_sweep(rows, out / "moment_arms.png",
                                    f"{Path(model_path).name}: moment arm = -dL/dq (one joint swept, others at 0)")
    return [final_path(csv_path), final_path(png_path)]


def model_finger_length_mm(model: mujoco.MjModel) -> float:
    """Total finger length: MCP->PIP->DIP joint anchors, then DIP -> site ``fingertip``, at qpos0."""
    names = {model.site(i).name for i in range(model.nsite)}
    if "fingertip" not in names:
        raise ModelError("finger_length_mm normalisation needs a site named 'fingertip' in the model")
    joints = sorted({j for a in tendon_actuators(model) if a.kind == "muscle" for j in a.joints},
                    key=lambda j: int(named(model).dof(j)))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    points = [data.xanchor[model.joint(j).id].copy() for j in joints] + [data.site_xpos[model.site("fingertip").id]]
    return float(1000.0 * sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:])))


@dataclass
class FitOutcome:
    summary: list[dict]       # per (muscle, joint): rmse before/after
    run_time_s: float
    optimiser_s: float
    n_evaluations: int
    files: dict[str, Path]
    report: dict


def _check_config_against_model(cfg: FitConfig, source: Path, model: mujoco.MjModel,
                                actuators: dict[str, TendonActuator]) -> None:
    for name, fit in cfg.muscles.items():
        if name not in actuators:
            raise SpecError(f"{source}: field 'muscles.{name}': unknown muscle {name!r} (model has tendon "
                            f"actuators: {', '.join(actuators)})")
        act = actuators[name]
        for joint in fit.joints:
            if joint not in act.joints:
                raise SpecError(f"{source}: field 'muscles.{name}.joints': {name} does not span {joint!r} "
                                f"(allowed: {', '.join(act.joints)})")
        path = path_elements(model, act.tendon_id)
        path_site_names = [model.site(i).name for k, i in path if k == "site"]
        path_geom_names = [model.geom(i).name for k, i in path if k == "geom"]
        for field, given, allowed in (("sites", fit.sites, path_site_names), ("wraps", fit.wraps, path_geom_names)):
            for item in given or []:
                if item not in allowed:
                    raise SpecError(f"{source}: field 'muscles.{name}.{field}': {item!r} is not in {name}'s path "
                                    f"(allowed: {', '.join(allowed) or 'none'})")
    for joint in operating_posture(cfg):
        if joint not in set(named(model).joint_names):
            raise SpecError(f"{source}: field 'operating_posture_deg': unknown joint {joint!r}")



def operating_posture(cfg: FitConfig) -> dict[str, float]:
    """Joint angles (deg) where fibre lengths are kept: the file's, else the model's mid posture."""
    return dict(MID_POSTURE_DEG) if cfg.operating_posture_deg is None else dict(cfg.operating_posture_deg)


def check_fit(config_path: Path) -> tuple[FitConfig, mujoco.MjModel, dict[str, TendonActuator], list[Point]]:
    """Everything ``fit-moment-arms`` checks before it fits (and ``fingerexo validate``): the config, the
    model and the names it must have, the data files against the model."""
    cfg = load_fit_config(config_path)
    model = load_model(cfg.model)
    actuators = {a.name: a for a in tendon_actuators(model)}
    _check_config_against_model(cfg, Path(config_path), model, actuators)
    return cfg, model, actuators, _read_data(cfg, model)


def _read_data(cfg: FitConfig, model: mujoco.MjModel) -> list[Point]:
    points: list[Point] = []
    for entry in cfg.data:
        scale = 1.0
        if entry.finger_length_mm is not None:
            scale = model_finger_length_mm(model) / entry.finger_length_mm
        file_points = read_csv(entry.path, scale)
        check_against_model(file_points, model, str(cfg.model))
        points += file_points
    return points


def _targets(cfg: FitConfig, source: Path, curves: dict[tuple[str, str], Curve], fits: dict[tuple[str, str], PolyFit],
             actuators: dict[str, TendonActuator]) -> list[Target]:
    targets = []
    for muscle, fit in cfg.muscles.items():
        for joint in fit.joints:
            key = (muscle, joint)
            if key not in curves:
                have = ", ".join(f"{m} {j}" for m, j in curves) or "none"
                raise SpecError(f"{source}: field 'muscles.{muscle}.joints': no multi-angle data for {muscle} at "
                                f"{joint} in the data files (curves present: {have})")
            curve = curves[key]
            if cfg.target == "fit":
                angles = angle_grid(min(curve.angles_deg), max(curve.angles_deg), cfg.angle_step_deg)
                values = fits[key].predict(angles)
            else:
                angles = np.unique(curve.angles_deg)
                values = np.array([np.mean([r for a, r in zip(curve.angles_deg, curve.moment_arms_mm) if a == angle])
                                   for angle in angles])
            targets.append(Target(muscle, actuators[muscle].tendon_id, joint, tuple(float(a) for a in angles),
                                  tuple(float(v) for v in values)))
    return targets


def _mean_arm(evaluator: MomentArmEvaluator, model: mujoco.MjModel, tendon_id: int, joint: str,
              angle_deg: float | None, step: float) -> float:
    if angle_deg is not None:
        return float(evaluator.moment_arms_mm(joint, angle_deg)[tendon_id])
    lo, hi = joint_range_deg(model, joint)
    grid = angle_grid(max(lo, CHECK_SPAN_DEG[0]), min(hi, CHECK_SPAN_DEG[1]), step)
    return float(np.mean([evaluator.moment_arms_mm(joint, a)[tendon_id] for a in grid]))


def _lengths_at(model: mujoco.MjModel, posture_deg: dict[str, float]) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    for joint, value in posture_deg.items():
        data.qpos[named(model).qpos(joint)] = np.deg2rad(value)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_tendon(model, data)
    return data.ten_length.copy()


def _path_objects(cfg: FitConfig, model: mujoco.MjModel, actuators: dict) -> tuple[dict[int, set[str]], dict[int, set[str]]]:
    """Site and wrap-geom ids to optimise -> the fitted muscles that use them (the config's, or those
    next to the fitted joints)."""
    sites: dict[int, set[str]] = {}
    geoms: dict[int, set[str]] = {}
    for muscle, fit in cfg.muscles.items():
        tendon = actuators[muscle].tendon_id
        auto_sites, auto_geoms = default_path_objects(model, tendon, fit.joints)
        chosen_sites = [model.site(s).id for s in fit.sites] if fit.sites is not None else auto_sites
        chosen_geoms = [model.geom(g).id for g in fit.wraps] if fit.wraps is not None else auto_geoms
        for s in chosen_sites:
            sites.setdefault(s, set()).add(muscle)
        for g in chosen_geoms:
            geoms.setdefault(g, set()).add(muscle)
    return sites, geoms


def _fit_blocks(cfg: FitConfig, targets, curves, before, after, ev0, ev1) -> list[dict]:
    """Per fitted (muscle, joint): the target, the model before/after at the target and at the data."""
    blocks = []
    for t in targets:
        curve = curves[(t.muscle, t.joint)]
        data_before = np.array([ev0.moment_arms_mm(t.joint, a)[t.tendon_id] for a in curve.angles_deg])
        data_after = np.array([ev1.moment_arms_mm(t.joint, a)[t.tendon_id] for a in curve.angles_deg])
        data_mm = np.array(curve.moment_arms_mm)
        blocks.append({
            "muscle": t.muscle, "joint": t.joint, "target": cfg.target, "sources": list(curve.sources),
            "angles_deg": list(t.angles_deg), "target_mm": list(t.target_mm),
            "model_before_mm": before[(t.muscle, t.joint)]["model_mm"],
            "model_after_mm": after[(t.muscle, t.joint)]["model_mm"],
            "rmse_before_mm": before[(t.muscle, t.joint)]["rmse_mm"],
            "rmse_after_mm": after[(t.muscle, t.joint)]["rmse_mm"],
            "data_angles_deg": list(curve.angles_deg), "data_mm": list(curve.moment_arms_mm),
            "rmse_vs_data_before_mm": float(np.sqrt(np.mean((data_before - data_mm) ** 2))),
            "rmse_vs_data_after_mm": float(np.sqrt(np.mean((data_after - data_mm) ** 2))),
        })
    return blocks


def _check_rows(cfg: FitConfig, checks, actuators, ev0, ev1, model0, model) -> list[dict]:
    """The single-value checks (data not fitted) against the model before and after."""
    check_rows = []
    for c in checks:
        tendon = actuators[c.muscle].tendon_id
        check_rows.append({
            "muscle": c.muscle, "joint": c.joint, "source": c.source, "value_mm": c.moment_arm_mm,
            "angle_deg": c.angle_deg if c.angle_deg is not None
            else f"mean {CHECK_SPAN_DEG[0]:g}-{CHECK_SPAN_DEG[1]:g}",
            "model_before_mm": _mean_arm(ev0, model0, tendon, c.joint, c.angle_deg, cfg.angle_step_deg),
            "model_after_mm": _mean_arm(ev1, model, tendon, c.joint, c.angle_deg, cfg.angle_step_deg)})
    return check_rows


def _unfitted_changes(cfg: FitConfig, targets, actuators, model, ev0, ev1) -> list[dict]:
    """Moment arms of (muscle, joint) pairs that were not fitted but changed (shared path objects)."""
    fitted_pairs = {(t.muscle, t.joint) for t in targets}
    other_changes = []
    for act in actuators.values():
        for joint in act.joints:
            if (act.name, joint) in fitted_pairs:
                continue
            lo, hi = joint_range_deg(model, joint)
            grid = angle_grid(lo, hi, cfg.angle_step_deg)
            diff = [ev1.moment_arms_mm(joint, a)[act.tendon_id] - ev0.moment_arms_mm(joint, a)[act.tendon_id]
                    for a in grid]
            change = float(np.max(np.abs(diff)))
            if change > 1e-6:
                other_changes.append({"muscle": act.name, "joint": joint, "max_abs_change_mm": change,
                                      "angle_range_deg": [lo, hi]})
    return other_changes


def _write_fitted_model(cfg: FitConfig, config_path: Path, out: Path, problem, result, actuators, model0, model,
                        ev1, targets):
    """The optimised model through MjSpec (lengthranges shifted to keep fibre lengths at the operating
    posture), written atomically and read back: (path, saved model, changed objects, length shifts,
    max moment-arm difference of the saved model from the optimised one, mm)."""
    spec = mujoco.MjSpec.from_file(str(cfg.model))
    changed = write_back(spec, problem, result.z_mm)
    length_shift = {}
    lengths0 = _lengths_at(model0, operating_posture(cfg))
    lengths1 = _lengths_at(model, operating_posture(cfg))
    for act in actuators.values():
        delta = float(lengths1[act.tendon_id] - lengths0[act.tendon_id])
        if abs(delta) < 1e-9:
            continue
        length_shift[act.name] = {"path_length_change_mm": 1000 * delta, "lengthrange_shifted": False}
        actuator = spec.actuator(act.name)
        if cfg.keep_operating_length and act.kind == "muscle" and np.any(np.array(actuator.lengthrange) > 0):
            actuator.lengthrange = np.array(actuator.lengthrange) + delta
            length_shift[act.name]["lengthrange_shifted"] = True
    name = cfg.output_model or f"{Path(cfg.model).stem}_fitted.xml"
    header = (f"<!-- Optimised by `fingerexo fit-moment-arms {config_path.name}` from {Path(cfg.model).name} "
              f"(paper Eq. 2): changed {', '.join(changed)}. See report.json. -->\n")
    try:
        xml = spec.to_xml()
    except Exception as exc:
        raise ModelError(f"{cfg.model}: cannot write the optimised model: {one_line(exc)}") from None
    model_path = write_text(out / name, header + xml)
    saved = load_model(model_path)
    ev_saved = MomentArmEvaluator(saved)
    saved_diff = max(float(np.max(np.abs(ev_saved.moment_arms_mm(t.joint, a) - ev1.moment_arms_mm(t.joint, a))))
                     for t in targets for a in t.angles_deg)
    return model_path, saved, changed, length_shift, saved_diff


def fit_moment_arms(config_path: Path, out: Path) -> FitOutcome:
    """Model fidelity (``fingerexo fit-moment-arms``): fit measured moment-arm curves (Eq. 2) and move the
    model's path points to match them.

    Writes into ``out``: the data fits, the optimised MJCF, ``report.json`` (RMSE per muscle and joint before
    and after, mm) and the paper's Figs. 4, 6 and 7.

    Parameters
    ----------
    config_path : Path
        Fit YAML (``model``, moment-arm CSVs with their sources, ``muscles``/``joints``, ``eps``).
    out : Path
        Output folder.

    Returns
    -------
    FitOutcome
        ``summary`` (per muscle and joint: RMSE before and after, mm), ``run_time_s`` and ``optimiser_s`` (s),
        ``n_evaluations``, ``files`` (name -> path) and ``report``.

    Raises
    ------
    SpecError
        Bad fit YAML.
    DataError
        A moment-arm CSV that is missing, not UTF-8 or lacks its columns.
    ModelError
        The model lacks a muscle or joint the fit names.

    Examples
    --------
    >>> from fingerexo_cli import fit_moment_arms
    >>> outcome = fit_moment_arms("configs/moment_arms.yaml", "results/moment_arms")
    >>> all(r["rmse_after_mm"] <= r["rmse_before_mm"] for r in outcome.summary)
    True
    """
    start = time.perf_counter()
    config_path = Path(config_path)
    out = Path(out)
    cfg, model, actuators, points = check_fit(config_path)
    with committed_folder(out, "fit-moment-arms") as out:

        # 1-2. data and their second-order fits (Table 1, Fig. 4)
        curves, checks = split_curves_and_checks(points)
        fits = {key: fit_polynomial(c.angles_deg, c.moment_arms_mm) for key, c in curves.items()}
        targets = _targets(cfg, config_path, curves, fits, actuators)

        # 3. Eq. (2)
        sites, geoms = _path_objects(cfg, model, actuators)
        params = make_parameters(model, sites, geoms, cfg.eps_point_mm, cfg.eps_wrap_pos_mm, cfg.eps_radius_frac)
        if not params:
            raise SpecError(f"{config_path}: nothing to optimise: no path sites or wraps at the fitted joints, "
                            f"or every eps is 0")
        fitted_tendons = [actuators[m].tendon_id for m in cfg.muscles]
        model0 = load_model(cfg.model)            # untouched copy for the 'before' sweeps and Fig. 7
        problem = PathProblem(model, targets, params, fitted_tendons, cfg.clearance_mm)
        z0 = np.zeros(len(params))
        before = block_rmse(problem, z0)
        result = solve(problem, max_iter=cfg.max_iter)
        after = block_rmse(problem, result.z_mm)
        problem.apply(result.z_mm)

        # the model before/after at the data points, the checks, and everything not fitted
        ev0, ev1 = MomentArmEvaluator(model0), MomentArmEvaluator(model)
        blocks = _fit_blocks(cfg, targets, curves, before, after, ev0, ev1)
        check_rows = _check_rows(cfg, checks, actuators, ev0, ev1, model0, model)
        other_changes = _unfitted_changes(cfg, targets, actuators, model, ev0, ev1)

        # 4. write the optimised model through MjSpec
        model_path, saved, changed, length_shift, saved_diff = _write_fitted_model(
            cfg, config_path, out, problem, result, actuators, model0, model, ev1, targets)

        eps = np.array([p.eps_mm for p in params])
        parameters = [{
            "name": p.name, "object": p.obj, "kind": p.kind, "axis": "xyz"[p.axis] if p.kind != "geom_radius" else None,
            "used_by": list(p.used_by), "before_m": p.x0_m, "after_m": p.x0_m + z / 1000.0, "change_mm": float(z),
            "bound_mm": [-p.eps_mm, p.eps_mm], "at_bound": bool(abs(z) >= p.eps_mm - AT_BOUND_MM),
        } for p, z in zip(params, result.z_mm)]
        muscles_report = {}
        for b in blocks:
            entry = muscles_report.setdefault(b["muscle"], {"joints": {}, "parameters": [
                p.name for p in params if b["muscle"] in p.used_by]})
            entry["joints"][b["joint"]] = {k: v for k, v in b.items() if k not in ("muscle", "joint")}
        report = {
            "config": str(config_path), "model": str(cfg.model), "optimised_model": str(final_path(model_path)),
            "equation": "J(X) = sum_muscles sum_joints sum_angles (r_mod - r_exp)^2, -eps <= X - X0 <= eps (Eq. 2)",
            "settings": cfg.model_dump(mode="json"),
            "data_fits": [{"muscle": k[0], "joint": k[1], "sources": list(curves[k].sources), **f.summary()}
                          for k, f in fits.items()],
            "checks": check_rows,
            "muscles": muscles_report,
            "parameters": parameters,
            "n_parameters_at_bound": int(sum(p["at_bound"] for p in parameters)),
            "bounds_respected": bool(np.all(np.abs(result.z_mm) <= eps + 1e-9)),
            "clearance_respected": result.clearance_respected,
            "conditioning": {"before": result.conditioning_before, "after": result.conditioning_after,
                             "units": "mm of moment arm per mm of parameter (residual Jacobian dr/dz)"},
            "wrap_clearance_mm": {"min_before": result.min_clearance_before_mm,
                                  "min_after": result.min_clearance_after_mm,
                                  "lower_bound": float(np.min(result.clearance_lower_mm)) if result.clearance_lower_mm.size
                                  else None,
                                  "pairs": [f"{p.site} next to {p.geom}" for p in problem.pairs]},
            "optimiser": {"method": "scipy trust-constr (interior point)", "status": result.status,
                          "message": result.message, "iterations": result.nit, "model_evaluations": result.nfev,
                          "objective_before_mm2": result.objective_before, "objective_after_mm2": result.objective_after,
                          "wall_s": result.wall_s},
            "unfitted_moment_arm_changes": other_changes,
            "path_length_at_operating_posture": length_shift,
            "saved_model_max_moment_arm_diff_mm": saved_diff,
        }

        files = {"model": model_path,
                 "data_fits_png": plots.plot_data_fits({(t.muscle, t.joint): curves[(t.muscle, t.joint)] for t in targets},
                                                       fits, checks, out / "data_fits.png"),
                 "moment_arms_png": plots.plot_before_after(blocks, out / "moment_arms_before_after.png"),
                 "paths_png": plots.plot_paths(model0, saved, [actuators[m].tendon for m in cfg.muscles],
                                               [{"mcp": 0.0, "pip": 0.0, "dip": 0.0},
                                                operating_posture(cfg)], out / "paths_before_after.png")}
        run_time = time.perf_counter() - start
        report["run_time_s"] = run_time
        files["report"] = write_text(out / "report.json", json.dumps(report, indent=2, default=str))
        summary = [{"muscle": b["muscle"], "joint": b["joint"], "rmse_before_mm": b["rmse_before_mm"],
                    "rmse_after_mm": b["rmse_after_mm"]} for b in blocks]
        files = {key: final_path(value) for key, value in files.items()}
        return FitOutcome(summary, run_time, result.wall_s, result.nfev, files, report)
