# The ensemble of the pretension-fitted variant (calibrate_plausible_pretension.yaml): the calibration ensemble: the near-optimal fits of configs/calibrate_plausible.yaml (objective within
# `margin` of the best feasible one; the objective is in squared prior-SD units), thinned for diversity
# by farthest-point sampling in the values scaled by their prior SDs; the medoid is the central member.
# Run: fingerexo ensemble configs/ensemble_plausible_pretension.yaml --from data/calibrate_plausible_pretension
# then: fingerexo reproduce --ensemble models/ensemble_plausible_pretension.csv
description: "Eight plausible calibrations with the cable pretension fitted (strapped)"
calibration: calibrate_plausible_pretension.yaml
members: 8
margin: 3.0
