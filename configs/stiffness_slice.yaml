# The stiffness study's slice that `fingerexo reproduce` runs by default (the whole grid with --full:
# configs/stiffness.yaml): the healthy trial with k1, k2 at both ends of the paper's range (250, 750 N/m)
# and k3 = 250..1000, k4 = 250..1100 N/m in 6 levels each -> 2 x 2 x 6 x 6 = 144 cases.
#   fingerexo sweep configs/stiffness_slice.yaml
trial: healthy.yaml
sweep:
  design: grid
  parameters:
    k1: [250, 750]
    k2: [250, 750]
    k3: [250, 400, 550, 700, 850, 1000]
    k4: [250, 420, 590, 760, 930, 1100]
series: none
time_limit_s: 120
