# The rocking exoskeleton module (the device of models/finger_exo_rocking.xml: links on strap hinges) on the index finger of MyoSuite's MyoHand
# (Apache-2.0, read from ../shared/external/, never copied). A trial names this file as its model.
host: ../../../shared/external/myo_sim/hand/myohand.xml
modules:
  - base: secondmc
    segments: {proxph: proxph2, midph: midph2, distph: distph2}
    joints: {mcp: mcp2_flexion, pip: pm2_flexion, dip: md2_flexion}
    topology: rocking
    # the finger's names in the hand's, so that the finger's trials (configs/healthy.yaml, the experiments,
    # fingerexo reproduce --model) run here as they are: MyoHand's index muscles (MoBL-ARMS names); the wrist
    # and the index's abduction held at 0; the motion started 10 deg into flexion (at 0 deg the hand's finger
    # joints sit on their stops, ranges 0..90 deg)
    roles:
      muscles: {FDSI: FDS2, FDPI: FDP2, EDCI: EDC2, EIP: EIP}
      held_deg: {pro_sup: 0, deviation: 0, flexion: 0, mcp2_abduction: 0}
      rest_offset_deg: {mcp: 10, pip: 10}
