"""Pydantic models of a trial spec (``fingerexo run CONFIG.yaml``). Unknown keys are rejected.

Units are in the field names or descriptions: angles in degrees, stiffness in N/m (springs) or as a
scale factor, forces in N, times in s.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator

from fingerexo_cli.config.base import Strict
from fingerexo_cli.names import EXO_JOINTS, EXOTENDONS, FINGER_JOINTS
from fingerexo_cli.paths import DEFAULT_MODEL



class JointMotion(Strict):
    """Eq. (1): theta = offset + amplitude sin(2 pi f t + phase)."""

    amplitude_deg: float = Field(description="half the peak-to-peak excursion, deg", ge=0, le=180)
    offset_deg: float | None = Field(None, description="mean angle, deg (default: amplitude, so the motion starts at 0)")
    phase_deg: float = Field(-90.0, description="phase, deg (-90: start at rest at offset - amplitude)")


class Coupling(Strict):
    source: str = Field(description="joint this one follows")
    ratio: float = Field(description="theta = ratio * theta_source (DIP = 2/3 PIP)", ge=-10, le=10)


def _default_joints() -> dict[str, JointMotion]:
    # Default motion: MCP 0->60, PIP 0->75, DIP 0->50 deg at 0.25 Hz (Agarwal et al. 2016, §3.5, Eq. 1).
    return {"mcp": JointMotion(amplitude_deg=30.0), "pip": JointMotion(amplitude_deg=37.5)}


class TrajectorySpec(Strict):
    """Eq. (1) sinusoids (``joints``, ``coupled``) or, with ``file`` set, an OpenSim motion (.mot/.sto)
    tracked over ``[start_s, end_s]`` of its time (shifted to start at t = 0; ``duration_s`` is then
    ``end_s - start_s``). ``held_deg`` joints are held in both cases."""

    duration_s: float = Field(4.0, description="trial duration, s (with file: end_s - start_s)", gt=0, le=600)
    frequency_hz: float = Field(0.25, description="frequency of Eq. (1), Hz", gt=0, le=20)
    joints: dict[str, JointMotion] = Field(default_factory=_default_joints)
    coupled: dict[str, Coupling] = Field(
        default_factory=lambda: {"dip": Coupling(source="pip", ratio=2.0 / 3.0)})
    held_deg: dict[str, float] = Field(
        default_factory=lambda: dict.fromkeys(EXO_JOINTS, 0.0),
        description="joints held at a constant angle, deg (the exoskeleton's relative angles)")
    file: str | None = Field(
        None, description="OpenSim motion (.mot/.sto) to track instead of Eq. (1), relative to the YAML file's folder")
    columns: dict[str, str] | None = Field(
        None, description="model joint -> file column (default: every column of the file, same name)")
    filter_hz: float = Field(6.0, description="low-pass cut-off for the file's coordinates, Hz (<= 0: none), "
                                              "OpenSim CMC's lowpass_cutoff_frequency", le=1e4)
    start_s: float | None = Field(None, description="file time at which the trial starts, s (default: the first)")
    end_s: float | None = Field(None, description="file time at which the trial ends, s (default: start_s + "
                                                  "duration_s if duration_s is given, else the last)")

    @model_validator(mode="before")
    @classmethod
    def _time_range_of_file(cls, data):
        """With ``file``: fill in start_s/end_s (from the file where not given) and derive duration_s."""
        if not isinstance(data, dict) or not data.get("file"):
            return data
        for key in ("joints", "coupled"):
            if data.get(key):
                raise ValueError(f"'{key}' (Eq. 1) cannot be combined with 'file'")
        data = dict(data)
        data.setdefault("joints", {})
        data.setdefault("coupled", {})
        start, end, duration = data.get("start_s"), data.get("end_s"), data.get("duration_s")
        try:
            start = None if start is None else float(start)
            end = None if end is None else float(end)
            duration = None if duration is None else float(duration)
        except (TypeError, ValueError):
            return data  # the field validators report the type error
        if start is None or (end is None and duration is None):
            raise ValueError("with file, start_s and end_s (or duration_s) are needed; the planning step "
                             "(fingerexo_cli.batch.plan.trial_from_dict) fills them in from the file")
        if end is None:
            end = start + duration
        elif duration is not None and "duration_s" in data and abs(duration - (end - start)) > 1e-9:
            raise ValueError(f"duration_s {duration:g} must equal end_s - start_s = {end - start:g} "
                             f"(or be left out) when file is set")
        if end <= start:
            raise ValueError(f"end_s {end:g} must be after start_s {start:g}")
        data.update(start_s=start, end_s=end, duration_s=end - start)
        return data

    @model_validator(mode="after")
    def _coupling_sources_exist(self):
        for name, coupling in self.coupled.items():
            if coupling.source not in self.joints:
                raise ValueError(f"coupled.{name}.source '{coupling.source}' is not one of joints {sorted(self.joints)}")
        return self


def _default_weights() -> dict[str, float]:
    # Eq. (3): w_fin = 1000, w_exo = 0.1 (paper §3.4).
    return {**dict.fromkeys(FINGER_JOINTS, 1000.0), **dict.fromkeys(EXO_JOINTS, 0.1)}


class CMCSettings(Strict):
    interval_s: float = Field(0.01, description="control interval, s", gt=0, le=0.1)
    kp: float = Field(100.0, description="proportional gain, 1/s^2", ge=0)
    kv: float = Field(20.0, description="derivative gain, 1/s", ge=0)
    target: Literal["slow", "fast"] = Field("slow", description="slow: tracking in the cost (Eq. 3); fast: equality")
    weights: dict[str, float] = Field(default_factory=_default_weights,
                                      description="tracking weight per joint (Eq. 3), (rad/s^2)^-2")
    primary_weight: float = Field(1.0, description="joints with weight >= this are the tracked finger joints", gt=0)
    reserve_joints: list[str] | None = Field(
        None, description="joints with a reserve actuator (default: the tracked finger joints, weight >= primary_weight)")
    reserve_torque_Nm: float = Field(0.001, description="reserve actuator optimal torque, N m (cost = (tau/this)^2)", gt=0)
    reserve_limit: float = Field(1000.0, description="reserve control bound, multiples of the optimal torque", gt=0)
    residual_force_N: float = Field(
        1.0, description="optimal force of the residual forces on a free-floating root, N (cost = (F/this)^2; "
                         "OpenSim's RRA/CMC residual actuators, Delp et al. 2007)", gt=0)
    residual_moment_Nm: float = Field(1.0, description="optimal moment of the root's residual moments, N m", gt=0)
    residual_limit: float = Field(1.0e4, description="residual control bound, multiples of the optimal force "
                                                     "(OpenSim's example RRA actuators: +-10000)", gt=0)
    max_residual_ratio: float = Field(
        0.05, description="peak residual force over the root subtree's weight above which a trial is "
                          "'residual_limited' (peak residual forces under 5 % of the external force: "
                          "Hicks et al. 2015, J Biomech Eng 137:020905)", gt=0)
    error_limit_deg: float = Field(10.0, description="tracking error that ends the trial as infeasible, deg", gt=0)
    timestep_s: float | None = Field(None, description="simulation time step, s (default: the model's)", gt=0, le=0.01)
    initial_equilibrium: bool = Field(True, description="start from activations that hold the initial posture")
    solver: str = Field(
        "daqp", description="QP solver: daqp (DAQP called directly, warm-started; OSQP where it finds no "
                            "optimum), osqp (OSQP every step), or any solver qpsolvers finds installed "
                            "(proxqp, clarabel, ...; `fingerexo validate` lists them)")
    max_reserve_ratio: float = Field(
        0.1, description="reserve ratio (peak reserve / peak net actuator torque at the reserved joints) above "
                         "which a trial is 'reserve_limited', not 'ok': the reserves, not the actuators, tracked",
        gt=0)

    @field_validator("weights")
    @classmethod
    def _weights_non_negative(cls, value):
        for joint, weight in value.items():
            if not weight >= 0:
                raise ValueError(f"{joint}: a tracking weight must be >= 0, got {weight}")
        return value


class MuscleEdit(Strict):
    f0_scale: float = Field(1.0, description="max isometric force x factor", ge=0, le=10)
    l_opt_scale: float = Field(1.0, description="optimal fibre length x factor, tendon slack length fixed", gt=0, le=3)


class JointEdit(Strict):
    stiffness_scale: float = Field(1.0, description="passive stiffness x factor", ge=0, le=100)
    damping_scale: float = Field(1.0, description="passive damping x factor", ge=0, le=100)


class DeviceSpec(Strict):
    """A device controller in the loop (``fingerexo_cli.control``): it sets the exotendon tensions."""

    controller: Literal["position", "impedance", "torque", "assist_as_needed"] = Field(
        description="controller name in fingerexo_cli.control.CONTROLLERS")
    rate_hz: float = Field(100.0, description="controller update rate, Hz", gt=0, le=10000)
    angle_sensor: Literal["encoder", "finger"] = Field(
        "encoder", description="angles the controller reads: the exoskeleton's joint encoders, or the "
                               "finger's joint angles (a calibrated estimate)")
    gains: dict[str, float | list[float]] = Field(
        default_factory=dict, description="controller parameters (N m/rad, N m s/rad, ...; see the class)")


class TrialSpec(Strict):
    """One CMC trial: model, design (k1-k4, misalignment), motion, CMC settings, bounds and edits.

    Every field is optional: the defaults are the paper's healthy trial on the default model. Unknown
    keys are refused. In YAML (``fingerexo run``) relative paths are taken from the file's folder;
    every field, its unit and bounds: the docs' "YAML fields" page, or ``fingerexo schema --kind trial``.

    Examples
    --------
    >>> from fingerexo_cli import TrialSpec, run_trial
    >>> spec = TrialSpec(k3=600, trajectory={"duration_s": 1.0}, cmc={"solver": "osqp"})
    >>> spec.cmc.interval_s, spec.trajectory.frequency_hz
    (0.01, 0.25)
    """

    model: Path = Field(DEFAULT_MODEL, description="MJCF model file (relative to the YAML file's folder)")
    k1: float | None = Field(None, description="spring k1 stiffness, N/m (default: the model's)", ge=0, le=1e5)
    k2: float | None = Field(None, description="spring k2 stiffness, N/m", ge=0, le=1e5)
    k3: float | None = Field(None, description="spring k3 stiffness, N/m", ge=0, le=1e5)
    k4: float | None = Field(None, description="spring k4 stiffness, N/m", ge=0, le=1e5)
    springs: dict[str, float] = Field(
        default_factory=dict, description="stiffness of any spring tendon by name, N/m (a second module's, e.g. "
                                          "middle_k3; k1-k4 are the fields above)")
    misalignment_mm: float | None = Field(None, description="dorsal offset of the exo hinges, mm", ge=0, le=20)
    design: dict[str, float] = Field(
        default_factory=dict,
        description="values of the model's design table (fingerexo_cli.model.anatomy.Design: exotendon_f0_N, "
                    "pulley_scale, ...) to regenerate a model written by `fingerexo build-models` with")
    trajectory: TrajectorySpec = Field(default_factory=TrajectorySpec,
                                       description="the reference motion: Eq. (1) per joint, or a motion file")
    cmc: CMCSettings = Field(default_factory=CMCSettings, description="computed muscle control settings")
    excitation_bounds: dict[str, tuple[float, float]] = Field(
        default_factory=dict, description="per-actuator excitation bounds [min, max] within [0, 1]")
    muscles: dict[str, MuscleEdit] = Field(default_factory=dict, description="per-muscle parameter edits")
    joints: dict[str, JointEdit] = Field(default_factory=dict, description="per-joint passive property edits")
    exotendons: list[str] = Field(default_factory=lambda: list(EXOTENDONS),
                                  description="actuators that belong to the device (the rest are muscles)")
    device: DeviceSpec | None = Field(None, description="device controller for the exotendons (default: CMC)")
    aggregate_joints: list[str] | None = Field(
        None, description="tracked joints that finger_angle_error_deg (Eq. 4, their mean RMS error) and "
                          "worst_joint_rms_deg summarise (default: the primary tracked joints, weight >= "
                          "cmc.primary_weight); rms_deg_<joint> is reported for every tracked joint")
    aggregate_muscles: list[str] | None = Field(
        None, description="muscles Eqs. 7-8's muscle averages (mean_muscle_force_N, mean_muscle_excitation, ...) "
                          "are taken over (default: every actuator that is not an exotendon); on a hand, the "
                          "finger's four")
    seed: int = Field(0, description="seed (used by randomised designs; the CMC itself is deterministic)")
    plausibility: bool = Field(False, description="also report where the model rests with every control at 0 "
                                                  "and, for a generated model, where its finger alone rests "
                                                  "relaxed (rest_*, relaxed_finger_* metrics; raw MuJoCo, "
                                                  "3 s each)")

    @field_validator("springs")
    @classmethod
    def _spring_stiffness_in_range(cls, value):
        for name, number in value.items():
            if not 0.0 <= number <= 1e5:
                raise ValueError(f"{name}: a spring stiffness must be within [0, 1e5] N/m, got {number}")
        return value

    @field_validator("design")
    @classmethod
    def _design_values_finite(cls, value):
        for name, number in value.items():
            if not math.isfinite(number):
                raise ValueError(f"{name}: must be a finite number, got {number}")
        return value

    @model_validator(mode="after")
    def _at_least_one_interval(self):
        if self.trajectory.duration_s < self.cmc.interval_s - 1e-12:
            raise ValueError(f"trajectory.duration_s {self.trajectory.duration_s:g} s is shorter than one control "
                             f"interval (cmc.interval_s {self.cmc.interval_s:g} s)")
        return self

    @field_validator("excitation_bounds")
    @classmethod
    def _bounds_in_unit_interval(cls, value):
        for name, (lo, hi) in value.items():
            if not (0.0 <= lo <= hi <= 1.0):
                raise ValueError(f"{name}: bounds must satisfy 0 <= min <= max <= 1, got [{lo}, {hi}]")
        return value
