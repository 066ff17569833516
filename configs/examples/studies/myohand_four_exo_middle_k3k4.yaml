# A stiffness study on one finger of the four-finger device (configs/examples/myohand_four_exo.yaml): the
# middle finger's k3 and k4 over the paper's ranges (§4.2: k3 250-1000, k4 250-1100 N/m), every other
# module at the paper's chosen design.   fingerexo sweep configs/examples/studies/myohand_four_exo_middle_k3k4.yaml
trial: ../myohand_four_exo.yaml
overrides: [trajectory.duration_s=2]
sweep:
  design: grid
  parameters:
    springs.middle_k3: [250, 1000]
    springs.middle_k4: [250, 1100]
series: none
time_limit_s: 300
