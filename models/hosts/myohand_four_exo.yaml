# One exoskeleton module per long finger of MyoSuite's MyoHand (index, middle, ring, little), each the
# device of models/finger_exo.xml placed by that finger's joints and segments, each with its own springs
# k1-k4 and exotendons TFD, TFP, TE (the index module's unprefixed). The host is read, never copied.
host: ../../../shared/external/myo_sim/hand/myohand.xml
modules:
  - base: secondmc
    segments: {proxph: proxph2, midph: midph2, distph: distph2}
    joints: {mcp: mcp2_flexion, pip: pm2_flexion, dip: md2_flexion}
  - prefix: middle_
    base: thirdmc
    segments: {proxph: proxph3, midph: midph3, distph: distph3}
    joints: {mcp: mcp3_flexion, pip: pm3_flexion, dip: md3_flexion}
  - prefix: ring_
    base: fourthmc
    segments: {proxph: proxph4, midph: midph4, distph: distph4}
    joints: {mcp: mcp4_flexion, pip: pm4_flexion, dip: md4_flexion}
  - prefix: little_
    base: fifthmc
    segments: {proxph: proxph5, midph: midph5, distph: distph5}
    joints: {mcp: mcp5_flexion, pip: pm5_flexion, dip: md5_flexion}
