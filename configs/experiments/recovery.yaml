description: "Rehabilitation progress (paper §3.5.5): finger muscles' excitation <= 0.15 and <= 0.85."
hypothesis: v
trial: ../healthy.yaml
variants:
  recovery_15:
    pathology: [{name: recovery, level: 0.15}]
  recovery_85:
    pathology: [{name: recovery, level: 0.85}]
