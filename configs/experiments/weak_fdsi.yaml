description: "Weak muscle by dystrophy (paper §3.5.1): FDSI max isometric force at 50 %."
hypothesis: i
trial: ../healthy.yaml
variants:
  weak_fdsi:
    pathology: [{name: weak_muscle_strength, muscle: FDSI, factor: 0.5}]
