# The exoskeleton module (the device of models/finger_exo.xml) on the index finger of MyoSuite's MyoHand
# (Apache-2.0, read from ../shared/external/, never copied). A trial names this file as its model.
host: ../../../shared/external/myo_sim/hand/myohand.xml
modules:
  - base: secondmc
    segments: {proxph: proxph2, midph: midph2, distph: distph2}
    joints: {mcp: mcp2_flexion, pip: pm2_flexion, dip: md2_flexion}
