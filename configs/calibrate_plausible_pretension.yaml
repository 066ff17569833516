# The plausible calibration with the cables' passive pretension fitted too (design.exotendon_fpmax free,
# prior 0): the variant calibrate_plausible.yaml fixes at 0. Kept to show what fitting it buys (the
# exotendon-force target met by passive tension) and costs (no error-driven device holds the finger).
# Calibration of the values the paper does not publish, bound by physiology and by their priors
# (the same three healthy-trial targets as calibrate_paper.yaml: Agarwal et al. 2016 §4.3.1-4.3.2).
# * targets: weight 100 = a 10 % miss costs as much as a value one prior SD from its centre;
# * priors: each value's centre is its prior design value (anatomy.Design, [ASSUMED] unless a source is
#   named) and its SD a quarter of its physical range (anatomy.DESIGN_BOUNDS, whose reasons are the
#   sources): values the targets do not identify stay near their priors instead of drifting to a bound;
# * constraints besides tracking and reserves: the relaxed finger alone rests flexed at every joint
#   (>= 5 deg) inside its range (Lee & Jung 2014, Int J Occup Saf Ergon 20:91: relaxed fingers rest
#   flexed, PIP the most), and with the device donned at zero command no joint leaves its range (the
#   trial's plausibility: true reports both, from raw MuJoCo holds: fingerexo_cli/model/plausibility.py).
# Nothing from the experiments or the stiffness grid enters: those are the predictions.
# Run: fingerexo calibrate configs/calibrate_plausible_pretension.yaml --out data/calibrate_plausible_pretension
description: "The plausible calibration with the cable pretension fitted (strapped)"
trial: healthy.yaml
overrides: [plausibility=true]
variables:
  design.exotendon_f0_N: {low: 10, high: 200}
  design.exotendon_fpmax: {low: 0.0, high: 1.3}
  design.exotendon_range_centre: {low: 0.8, high: 1.3}
  design.pulley_scale: {low: 0.5, high: 1.5}
  design.pip_dip_stiffness_scale: {low: 0.5, high: 4.0}
  design.pip_dip_springref_deg: {low: 0.0, high: 45.0}
  design.muscle_f0_scale: {low: 1.0, high: 2.65}
  design.wrist_flexion_deg: {low: -45.0, high: 45.0}
  design.tendon_slack_blend: {low: 0.0, high: 1.0}
  design.misalignment_mm: {low: 0.0, high: 10.0}
  design.spring_post_mm: {low: 3.0, high: 15.0}
  design.k4_axial_mm: {low: 8.0, high: 30.0}
objective:
  targets:
    mean_muscle_force_N: {value: 8.28, weight: 100.0}
    mean_exotendon_force_N: {value: 19.04, weight: 100.0}
    mean_muscle_excitation: {value: 0.05, weight: 100.0}
  priors:
    design.exotendon_f0_N: {mean: 60.0, sd: 47.5, source: "prior design [ASSUMED]; SD: bounds 10-200 N (small linear actuators / series-elastic cable drives)"}
    design.exotendon_fpmax: {mean: 0.0, sd: 0.325, source: "prior: no pretension [ASSUMED]; SD: bounds 0-1.3 (MuJoCo's muscle default)"}
    design.exotendon_range_centre: {mean: 1.0, sd: 0.125, source: "prior: optimal length mid-range (paper §3.1); SD: bounds 0.8-1.3"}
    design.pulley_scale: {mean: 1.0, sd: 0.25, source: "prior radii [ASSUMED, sized]; SD: bounds 0.5-1.5 (guides that fit on a finger)"}
    design.pip_dip_stiffness_scale: {mean: 1.0, sd: 0.875, source: "prior: K_MCP (PMC7775510) scaled by moment arm squared; SD: bounds 0.5-4 (no PIP/DIP data)"}
    design.pip_dip_springref_deg: {mean: 0.0, sd: 11.25, source: "prior 0 [ASSUMED, no source]; SD: bounds 0-45 deg"}
    design.muscle_f0_scale: {mean: 1.0, sd: 0.4125, source: "prior: Holzbaur 2005 forces (the paper's model); SD: bounds 1-2.65 (up to MoBL-ARMS, Saul 2015)"}
    design.wrist_flexion_deg: {mean: 0.0, sd: 22.5, source: "prior: neutral wrist [ASSUMED]; SD: bounds +-45 deg (MyoHand's wrist range)"}
    design.tendon_slack_blend: {mean: 0.0, sd: 0.25, source: "prior: MoBL-ARMS slack lengths (Saul 2015); SD: bounds 0-1 (to Holzbaur 2005's)"}
    design.misalignment_mm: {mean: 5.0, sd: 2.5, source: "prior [ASSUMED]; SD: bounds 0-10 mm (a hinge on the finger's dorsum)"}
    design.spring_post_mm: {mean: 6.0, sd: 3.0, source: "prior [ASSUMED]; SD: bounds 3-15 mm (a post between link and strap)"}
    design.k4_axial_mm: {mean: 15.0, sd: 5.5, source: "prior [ASSUMED]; SD: bounds 8-30 mm (within the proximal link)"}
constraints:
  - {metric: rms_deg_mcp, max: 2.5}
  - {metric: rms_deg_pip, max: 2.5}
  - {metric: rms_deg_dip, max: 2.5}
  - {metric: reserve_ratio, max: 0.1}
  - {metric: relaxed_finger_min_flexion_deg, min: 5.0}
  - {metric: relaxed_finger_past_range_deg, max: 2.0}
  - {metric: rest_past_range_deg, max: 2.0}
require_ok: true
penalty: 1000.0
n_trials: 600
seed: 0
sampler: tpe
n_startup_trials: 60
refine_fraction: 0.3
refine_step: 0.1
time_limit_s: 120
