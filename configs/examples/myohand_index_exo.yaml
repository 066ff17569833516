# The exoskeleton module on MyoSuite's MyoHand index finger (models/hosts/myohand_index_exo.yaml: the device
# of models/finger_exo.xml placed by the hand's own joints and segments), the paper's healthy motion
# (Agarwal et al. 2016, Eq. 1: MCP +60, PIP +75 deg, DIP = 2/3 PIP, 0.25 Hz) started 10 deg into flexion
# as configs/examples/myohand_index.yaml (at 0 deg the hand's joints sit on their stops).
#   fingerexo run configs/examples/myohand_index_exo.yaml
model: ../../models/hosts/myohand_index_exo.yaml
trajectory:
  joints:
    mcp2_flexion: {amplitude_deg: 30, offset_deg: 40}     # 10 -> 70 deg
    pm2_flexion: {amplitude_deg: 37.5, offset_deg: 47.5}  # 10 -> 85 deg
  coupled:
    md2_flexion: {source: pm2_flexion, ratio: 0.6667}
  held_deg: {pro_sup: 0, deviation: 0, flexion: 0, mcp2_abduction: 0}
