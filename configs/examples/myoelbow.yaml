# Elbow flexion 0->90 deg at 0.25 Hz on MyoSuite's myoElbow (1 joint, 6 muscles; the MuJoCo conversion
# of OpenSim's arm26).   fingerexo run configs/examples/myoelbow.yaml
model: ../../../shared/external/myoelbow/myo_sim/elbow/myoelbow_1dof6muscles.xml
trajectory:
  joints:
    r_elbow_flex: {amplitude_deg: 45}
  coupled: {}
exotendons: []
