# The calibration ensemble: the near-optimal fits of configs/calibrate_plausible_rocking.yaml (objective within
# `margin` of the best feasible one; the objective is in squared prior-SD units), thinned for diversity
# by farthest-point sampling in the values scaled by their prior SDs; the medoid is the central member.
# Run: fingerexo ensemble configs/ensemble_plausible_rocking.yaml [--from data/calibrate_plausible_rocking]
# then: fingerexo reproduce --ensemble models/ensemble_plausible_rocking.csv
description: "Eight plausible calibrations of the rocking finger + exoskeleton"
calibration: calibrate_plausible_rocking.yaml
members: 8
margin: 3.0
