# One exoskeleton module per long finger of MyoSuite's MyoHand (models/hosts/myohand_four_exo.yaml), all
# four fingers tracking the paper's healthy motion (Agarwal et al. 2016, Eq. 1: MCP +60, PIP +75 deg,
# DIP = 2/3 PIP, 0.25 Hz) started 10 deg into flexion (at 0 deg the hand's joints sit on their stops);
# the wrist held at 0 and the abductions kept near 0 by a light tracking weight (0.1, as the paper's exo
# joints; no reserves on them), the thumb free.
#   fingerexo run configs/examples/myohand_four_exo.yaml
model: ../../models/hosts/myohand_four_exo.yaml
trajectory:
  joints:
    mcp2_flexion: {amplitude_deg: 30, offset_deg: 40}
    pm2_flexion: {amplitude_deg: 37.5, offset_deg: 47.5}
    mcp3_flexion: {amplitude_deg: 30, offset_deg: 40}
    pm3_flexion: {amplitude_deg: 37.5, offset_deg: 47.5}
    mcp4_flexion: {amplitude_deg: 30, offset_deg: 40}
    pm4_flexion: {amplitude_deg: 37.5, offset_deg: 47.5}
    mcp5_flexion: {amplitude_deg: 30, offset_deg: 40}
    pm5_flexion: {amplitude_deg: 37.5, offset_deg: 47.5}
  coupled:
    md2_flexion: {source: pm2_flexion, ratio: 0.6667}
    md3_flexion: {source: pm3_flexion, ratio: 0.6667}
    md4_flexion: {source: pm4_flexion, ratio: 0.6667}
    md5_flexion: {source: pm5_flexion, ratio: 0.6667}
  held_deg: {pro_sup: 0, deviation: 0, flexion: 0, mcp2_abduction: 0, mcp3_abduction: 0, mcp4_abduction: 0,
             mcp5_abduction: 0}
exotendons: [TFD, TFP, TE, middle_TFD, middle_TFP, middle_TE, ring_TFD, ring_TFP, ring_TE, little_TFD, little_TFP,
             little_TE]
cmc:
  weights: {mcp2_flexion: 1000, pm2_flexion: 1000, md2_flexion: 1000, mcp3_flexion: 1000, pm3_flexion: 1000,
            md3_flexion: 1000, mcp4_flexion: 1000, pm4_flexion: 1000, md4_flexion: 1000, mcp5_flexion: 1000,
            pm5_flexion: 1000, md5_flexion: 1000, pro_sup: 1000, deviation: 1000, flexion: 1000,
            mcp2_abduction: 0.1, mcp3_abduction: 0.1, mcp4_abduction: 0.1, mcp5_abduction: 0.1}
