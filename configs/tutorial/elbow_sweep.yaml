# A sweep on your own model: the elbow flexors weakened (docs: Tutorials > Your own MuJoCo model).
trial: elbow.yaml
overrides: [trajectory.duration_s=2]
sweep:
  design: grid
  parameters:
    muscles.BIClong.f0_scale: [0.25, 0.5, 1.0]
    muscles.BRA.f0_scale: [0.25, 0.5, 1.0]
series: decimated
time_limit_s: 120
