# low exoskeleton stiffness (Paper Figs 10, 12, 13(a)): k1-k4 = 250, 275, 500, 600 N/m; otherwise the healthy trial.
model: ../models/finger_exo.xml
k1: 250
k2: 275
k3: 500
k4: 600
trajectory:
  duration_s: 4.0
  frequency_hz: 0.25
  joints:
    mcp: {amplitude_deg: 30.0}
    pip: {amplitude_deg: 37.5}
  coupled:
    dip: {source: pip, ratio: 0.6666667}
