# The paper's motion (Eq. 1, DIP = 2/3 PIP, 0.25 Hz) at 70 % of its amplitude, so that it stays inside
# myoFinger's joint ranges (MCP -25..60, PIP and DIP 0..60 deg; the paper's PIP 0->75 would hit the stop),
# on MyoSuite's myoFinger (4 joints, 5 muscles) with OpenSim-sized reserves of 1 N m:
# the model's muscles cannot produce the motion's torques, and the trial says so (reserve_limited).
#   fingerexo run configs/examples/myofinger.yaml
model: ../../../shared/external/myofinger/finger/myofinger_v0.xml
trajectory:
  joints:
    IFmcp: {amplitude_deg: 21}      # 0->42 deg
    IFpip: {amplitude_deg: 26.25}   # 0->52.5 deg
  coupled:
    IFdip: {source: IFpip, ratio: 0.6667}
cmc:
  reserve_torque_Nm: 1.0
exotendons: []
