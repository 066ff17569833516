description: "Imbalanced muscles (paper §3.5.3): flexor excitation 0.8 <= u <= 1. The tracking-error
  limit is lifted so the trial runs to the end and its RMS error is the measure, as in the paper."
hypothesis: iii
trial: ../healthy.yaml
variants:
  imbalance:
    pathology: [{name: imbalance, min: 0.8, max: 1.0, muscles: [FDSI, FDPI]}]
    set: {cmc.error_limit_deg: 360}
