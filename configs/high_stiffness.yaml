# high exoskeleton stiffness (Paper Figs 10, 12, 13(b)): k1-k4 = 800, 900, 1000, 1100 N/m; otherwise the healthy trial.
model: ../models/finger_exo.xml
k1: 800
k2: 900
k3: 1000
k4: 1100
trajectory:
  duration_s: 4.0
  frequency_hz: 0.25
  joints:
    mcp: {amplitude_deg: 30.0}
    pip: {amplitude_deg: 37.5}
  coupled:
    dip: {source: pip, ratio: 0.6666667}
