description: "Muscle contracture (paper §3.5.4): FDSI optimal fibre length at 90 %, tendon slack length fixed."
hypothesis: iv
trial: ../healthy.yaml
variants:
  contracture:
    pathology: [{name: contracture, muscle: FDSI, factor: 0.9}]
