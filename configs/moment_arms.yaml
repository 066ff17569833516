# Model fidelity (paper §3.3, Eq. 2): fit the flexor paths of models/finger_exo.xml to the moment-arm
# curves the paper fitted -- FDPI at MCP, PIP and DIP and FDSI at MCP -- here the MyoHand-derived curves
# of data/moment_arms/ (model-derived, not measured: see data/moment_arms/README.md). Ketchum 1978's
# single values are checks (reported, not fitted).  Run: fingerexo fit-moment-arms configs/moment_arms.yaml
model: ../models/finger_exo.xml
data:
  - ../data/moment_arms/myohand_index_model_derived.csv
  - ../data/moment_arms/ketchum1978_index.csv
muscles:
  FDPI: {joints: [mcp, pip, dip]}
  FDSI: {joints: [mcp]}
eps_point_mm: 3.0        # |X - X0| <= eps per coordinate of each path point (mm)
eps_wrap_pos_mm: 3.0     # ... of each wrap cylinder's centre (mm)
eps_radius_frac: 0.30    # ... of each wrap radius (fraction of the radius)
angle_step_deg: 5        # Eq. (2) angles: every 5 deg over each curve's data span
target: fit              # r_exp = the second-order polynomial fit (the paper); 'points' = the data themselves
clearance_mm: 0.2        # sites next to a wrap stay >= 0.2 mm outside it
keep_operating_length: true   # muscle lengthrange shifted by the path-length change at MCP 45, PIP 60, DIP 45 deg
