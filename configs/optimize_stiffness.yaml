# Design optimisation of the four spring stiffnesses (paper §4.2.4 asks the same of a 2592-case grid):
# Optuna TPE over continuous k1-k4 (N/m) within the grid's box, minimising the tracking error plus a
# tenth of the joint reaction force, with the reserves kept negligible.   fingerexo optimize configs/optimize_stiffness.yaml
trial: healthy.yaml
variables:
  k1: {low: 250, high: 750}
  k2: {low: 250, high: 750}
  k3: {low: 250, high: 1000}
  k4: {low: 250, high: 1100}
objective:
  terms: {finger_angle_error_deg: 1.0, joint_reaction_N: 0.1}
constraints:
  - {metric: reserve_ratio, max: 0.05}
n_trials: 150
seed: 0
initial_design: corners      # the 16 corners and the centre first: the best designs sit on bounds
refine_fraction: 0.5         # compass search around the best for the last half
time_limit_s: 60
