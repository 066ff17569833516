# What-if: the eight fits of ensemble_plausible.yaml with the cables' passive pretension at its prior,
# none (exotendon_fpmax 0: the exotendons as pure actuators). Not a refit: the members keep every other
# value; the table's target metrics are the calibration's, the members' own are in their scorecards.
# Run: fingerexo ensemble configs/ensemble_no_pretension.yaml --from data/calibrate_plausible
# then: fingerexo reproduce --ensemble models/ensemble_no_pretension.csv
description: "The plausible ensemble without cable pretension (what-if)"
calibration: calibrate_plausible.yaml
members: 8
margin: 3.0
set:
  design.exotendon_fpmax: 0.0
