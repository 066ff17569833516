description: "Weak muscle by limited neural excitation (paper §3.5.1): FDSI excitation <= 0.05."
hypothesis: i
trial: ../healthy.yaml
variants:
  weak_fdsi_excitation:
    pathology: [{name: weak_muscle_excitation, muscle: FDSI, max: 0.05}]
