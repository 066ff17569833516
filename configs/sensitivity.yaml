# Morris screening of the healthy trial's metrics to the model's assumed values (README "Sensitivity to
# the assumed parameters"): 4 trajectories x (6 + 1) = 28 evaluations of 2 s trials.
#   fingerexo sensitivity configs/sensitivity.yaml
# muscles.FDSI.f0_scale stands in for the choice of force set: MoBL-ARMS maximum isometric forces are
# about 2.6 x Holzbaur's, a larger spread than the range screened here.
trial: healthy.yaml
overrides: [trajectory.duration_s=2]
parameters:
  joints.pip.stiffness_scale: {low: 0.5, high: 2}
  joints.dip.stiffness_scale: {low: 0.5, high: 2}
  joints.pip.damping_scale: {low: 0.5, high: 2}
  joints.dip.damping_scale: {low: 0.5, high: 2}
  misalignment_mm: {low: 2, high: 8}
  muscles.FDSI.f0_scale: {low: 0.5, high: 1.5}
metrics: [finger_angle_error_deg, joint_reaction_N, exo_angle_metric_deg, mean_force_N_FDSI, mean_force_N_TE]
trajectories: 4
levels: 4
seed: 0
time_limit_s: 60
