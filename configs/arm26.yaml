# OpenSim's arm26 CMC tutorial on MyoSuite's myoElbow (the MuJoCo conversion of arm26): the settings of
# ../shared/peers/opensim_arm26/arm26_Setup_ComputedMuscleControl.xml and its task and reserve files.
# Cross-check: fingerexo compare-opensim configs/arm26.yaml --opensim-setup <that file> (README).
model: ../../shared/external/myoelbow/myo_sim/elbow/myoelbow_2dof6muscles.xml
trajectory:
  file: ../../shared/peers/opensim_arm26/arm26_InverseKinematics.mot   # 0-1 s, 120 Hz, degrees
  columns: {r_shoulder_elev: r_shoulder_elev, r_elbow_flex: r_elbow_flex}
  filter_hz: 6.0          # lowpass_cutoff_frequency
  start_s: 0.0            # initial_time
  end_s: 1.0              # final_time
  held_deg: {}
cmc:
  interval_s: 0.01        # cmc_time_window
  kp: 100                 # CMC_Joint kp (both joints)
  kv: 20                  # CMC_Joint kv
  target: fast            # use_fast_optimization_target: true
  weights: {r_shoulder_elev: 1.0, r_elbow_flex: 1.0}   # CMC_Joint weight
  reserve_joints: [r_shoulder_elev, r_elbow_flex]     # arm26_Reserve_Actuators.xml
  reserve_torque_Nm: 1.0  # reserve optimal_force 1 N m, controls unbounded (here +-1000)
# OpenSim's CMC raises every muscle's minimum control to 0.02 (its log says so); the same floor here.
excitation_bounds: {TRIlong: [0.02, 1], TRIlat: [0.02, 1], TRImed: [0.02, 1], BIClong: [0.02, 1],
                    BICshort: [0.02, 1], BRA: [0.02, 1]}
exotendons: []
