# The paper's index-finger motion (Agarwal et al. 2016, Eq. 1: MCP +60, PIP +75 deg, DIP = 2/3 PIP,
# 0.25 Hz) on MyoSuite's full hand (23 joints, 39 muscles; Apache-2.0, read from ../shared/external/).
# The excursions start 10 deg into flexion: at 0 deg the hand's finger joints sit on their stops (ranges
# 0..90 deg), where the limit's constraint force, not the muscles, would hold the finger.
# The wrist and the index's abduction are held at 0; every other joint (thumb, other fingers) is free.
# The hand has no exoskeleton: every actuator is a muscle.
#   fingerexo run configs/examples/myohand_index.yaml
model: ../../../shared/external/myo_sim/hand/myohand.xml
trajectory:
  joints:
    mcp2_flexion: {amplitude_deg: 30, offset_deg: 40}     # 10 -> 70 deg
    pm2_flexion: {amplitude_deg: 37.5, offset_deg: 47.5}  # 10 -> 85 deg
  coupled:
    md2_flexion: {source: pm2_flexion, ratio: 0.6667}
  held_deg: {pro_sup: 0, deviation: 0, flexion: 0, mcp2_abduction: 0}
exotendons: []
