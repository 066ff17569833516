# Your own model, tracked (docs: Tutorials > Your own MuJoCo model). MyoSuite's myoElbow: 1 joint, 6 muscles.
model: ../../../shared/external/myoelbow/myo_sim/elbow/myoelbow_1dof6muscles.xml
trajectory:
  duration_s: 4
  joints:
    r_elbow_flex: {amplitude_deg: 45}   # Eq. (1): 45 + 45 sin(2 pi 0.25 t - 90 deg): 0 -> 90 -> 0 deg
  coupled: {}                           # the finger's default couples DIP to PIP; this model has neither
exotendons: []                          # no device on this model: every actuator is a muscle
