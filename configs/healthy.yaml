# The paper's chosen design (Agarwal et al. 2016 §4.2.4): k1 = 275, k2 = 325, k3 = 550, k4 = 650 N/m,
# tracking MCP 0->60 deg, PIP 0->75 deg, DIP = 2/3 PIP at 0.25 Hz for 4 s.
model: ../models/finger_exo.xml
k1: 275
k2: 325
k3: 550
k4: 650
trajectory:
  duration_s: 4.0
  frequency_hz: 0.25
  joints:
    mcp: {amplitude_deg: 30.0}
    pip: {amplitude_deg: 37.5}
  coupled:
    dip: {source: pip, ratio: 0.6666667}
cmc:
  interval_s: 0.01
  kp: 100
  kv: 20
