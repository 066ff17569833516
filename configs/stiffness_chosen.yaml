# Paper Fig. 14: the healthy trial over k3 = 250..1000 and k4 = 250..1100 N/m (steps of 50) at the
# chosen k1 = 275, k2 = 325 N/m -> 16 x 18 = 288 cases.   fingerexo sweep configs/stiffness_chosen.yaml
trial: healthy.yaml
sweep:
  design: grid
  parameters:
    k1: [275]
    k2: [325]
    k3: {start: 250, stop: 1000, step: 50}
    k4: {start: 250, stop: 1100, step: 50}
series: none
time_limit_s: 60
