# The same elbow motion on MyoSuite's myoElbow with a 1-DoF exoskeleton motor at the elbow: the motor is
# the device (an exotendon in the paper's terms) and shares the torque with the muscles (Eq. 3).
#   fingerexo run configs/examples/myoelbow_exo.yaml
model: ../../../shared/external/myoelbow/myo_sim/elbow/myoelbow_1dof6muscles_1dofexo.xml
trajectory:
  joints:
    r_elbow_flex: {amplitude_deg: 45}
  coupled: {}
exotendons: [Exo]
