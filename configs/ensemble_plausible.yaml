# The calibration ensemble: the near-optimal fits of configs/calibrate_plausible.yaml (objective within
# `margin` of the best feasible one; the objective is in squared prior-SD units), thinned for diversity
# by farthest-point sampling in the values scaled by their prior SDs; the medoid is the central member.
# Run: fingerexo ensemble configs/ensemble_plausible.yaml [--from results/calibrate_plausible]
# then: fingerexo reproduce --ensemble results/ensemble_plausible/ensemble.csv
description: "Eight plausible calibrations of the strapped finger + exoskeleton"
calibration: calibrate_plausible.yaml
members: 8
margin: 3.0
