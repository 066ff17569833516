description: "Hypertonicity (paper §3.5.2): passive stiffness of MCP, PIP and DIP x 2."
hypothesis: ii
trial: ../healthy.yaml
variants:
  hypertonicity:
    pathology: [{name: hypertonicity, factor: 2.0}]
