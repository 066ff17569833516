# CI-sized study: the healthy trial shortened to 2 s, 2 x 2 x 3 = 12 stiffness cases (N/m); under a
# minute on 2 cores.   fingerexo sweep configs/smoke.yaml --out /tmp/smoke
trial: healthy.yaml
overrides: [trajectory.duration_s=2]
sweep:
  design: grid
  parameters:
    k1: [250, 750]
    k3: [400, 700]
    k4: [500, 800, 1100]
series: decimated
time_limit_s: 60
