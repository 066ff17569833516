# Calibration of the values the paper does not publish (models/README.md, [CAL]) to its healthy-trial
# numbers only (Agarwal et al. 2016 §4.3.1-4.3.2): mean muscle force 8.28 N and mean exotendon force
# 19.04 N (Eq. 7 averages over the four muscles and over the three exotendons), mean muscle excitation
# 0.05 (Eq. 8). Tracking (<= 2.5 deg RMS per finger joint) and reserves (<= 0.1) are constraints: tracking
# error is the controller's. Nothing from the experiments or the stiffness grid enters: those are the
# predictions. Run: fingerexo calibrate configs/calibrate_paper.yaml --apply (records the best feasible
# design in fingerexo_cli/model/calibration_paper.json, regenerates models/); configs/calibrate_paper_rocking.yaml
# is the same problem on the rocking topology.
description: "Paper healthy-trial calibration of the unpublished design values (strapped topology)"
trial: healthy.yaml
overrides: []
variables:                              # bounds inside anatomy.DESIGN_BOUNDS (physical limits)
  design.exotendon_f0_N: {low: 10, high: 200}
  design.exotendon_fpmax: {low: 0.0, high: 1.3}
  design.exotendon_range_centre: {low: 0.8, high: 1.3}
  design.pulley_scale: {low: 0.5, high: 1.5}
  design.pip_dip_stiffness_scale: {low: 0.5, high: 4.0}
  design.muscle_f0_scale: {low: 1.0, high: 2.65}
  design.wrist_flexion_deg: {low: -45.0, high: 45.0}
  design.tendon_slack_blend: {low: 0.0, high: 1.0}
  design.misalignment_mm: {low: 0.0, high: 10.0}
  design.spring_post_mm: {low: 3.0, high: 15.0}
  design.k4_axial_mm: {low: 8.0, high: 30.0}
objective:
  targets:
    mean_muscle_force_N: {value: 8.28, weight: 1.0}
    mean_exotendon_force_N: {value: 19.04, weight: 1.0}
    mean_muscle_excitation: {value: 0.05, weight: 1.0}
constraints:
  - {metric: rms_deg_mcp, max: 2.5}
  - {metric: rms_deg_pip, max: 2.5}
  - {metric: rms_deg_dip, max: 2.5}
  - {metric: reserve_ratio, max: 0.1}
require_ok: true
penalty: 1000.0
n_trials: 1000
seed: 0
sampler: tpe
n_startup_trials: 60
refine_fraction: 0.3
refine_step: 0.1
time_limit_s: 120
