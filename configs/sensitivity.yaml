# Morris screening of the healthy trial's metrics to the model's assumed and calibrated values (README
# "Sensitivity to the assumed parameters"): 4 trajectories x (8 + 1) = 36 evaluations of 2 s trials.
#   fingerexo sensitivity configs/sensitivity.yaml
# design.* values regenerate the model from its tables (anatomy.Design); their ranges bracket the [CAL]
# values inside the physical bounds (the default's: wrist -44.7 deg, slack blend 0.34, muscle F0 x 2.53, no cable
# pretension; exotendon_fpmax asks what a pretension would do).
trial: healthy.yaml
overrides: [trajectory.duration_s=2]
parameters:
  joints.pip.stiffness_scale: {low: 0.5, high: 2}
  joints.dip.stiffness_scale: {low: 0.5, high: 2}
  misalignment_mm: {low: 2, high: 10}
  design.spring_post_mm: {low: 3, high: 9}
  design.exotendon_fpmax: {low: 0.0, high: 0.3}
  design.muscle_f0_scale: {low: 1.5, high: 2.65}
  design.wrist_flexion_deg: {low: -45, high: -15}
  design.tendon_slack_blend: {low: 0.0, high: 0.7}
metrics: [finger_angle_error_deg, joint_reaction_N, mean_muscle_force_N, mean_exotendon_force_N, mean_muscle_excitation]
trajectories: 4
levels: 4
seed: 0
time_limit_s: 60
