# A first try on a model fingerexo has never seen: MyoSuite's myoElbow (1 joint, 6 muscles).
model: ../../../shared/external/myoelbow/myo_sim/elbow/myoelbow_1dof6muscles.xml
trajectory:
  joints:
    r_elbow_flex: {amplitude_deg: 45}
