# The paper's stiffness study (Agarwal et al. 2016 §4.2.4): the healthy trial over a grid of spring
# stiffnesses, N/m: k1, k2 in {250, 500, 750}, k3 = 250..1000 and k4 = 250..1100 in steps of 50
# -> 3 x 3 x 16 x 18 = 2592 cases.   fingerexo sweep configs/stiffness.yaml
trial: healthy.yaml
sweep:
  design: grid
  parameters:
    k1: [250, 500, 750]
    k2: [250, 500, 750]
    k3: {start: 250, stop: 1000, step: 50}
    k4: {start: 250, stop: 1100, step: 50}
series: decimated
time_limit_s: 60
