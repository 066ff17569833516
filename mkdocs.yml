site_name: fingerexo
site_description: Virtual prototyping of hand exoskeletons on MuJoCo (Agarwal et al. 2016, rebuilt)
repo_name: fingerexo
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  *.py
  results/*.json
  results/*.md
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.highlight]
markdown_extensions:
  - tables
  - toc: {permalink: true}
  - admonition
  - pymdownx.superfences
  - pymdownx.snippets: {base_path: [docs, "."], check_paths: true}
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
plugins:
  - search
  - gen-files: {scripts: [docs/gen_reference.py]}
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Stiffness study: tutorials/stiffness.md
      - Virtual experiments: tutorials/experiments.md
      - Reproduce the paper: tutorials/reproduce.md
      - Calibration: tutorials/calibrate.md
      - Design optimisation: tutorials/optimise.md
      - Sensitivity: tutorials/sensitivity.md
      - Device controllers: tutorials/devices.md
      - Discrepancy workflow: tutorials/diagnose.md
      - Model fidelity (moment arms): tutorials/fidelity.md
      - Your own MuJoCo model: tutorials/own-model.md
      - Your exoskeleton on your hand model: tutorials/hand-exo.md
  - The model:
      - Overview: model/index.md
      - Parameters and sources: model_sources.md
  - How the CMC works: cmc.md
  - Architecture: architecture.md
  - Reference:
      - Commands: reference/commands.md
      - YAML files: reference/yaml.md
      - YAML fields (generated): reference/yaml-fields.md
      - Output files: reference/outputs.md
      - OpenSim round trip: reference/opensim.md
      - Python API: reference/api.md
  - Failure behaviour: failure.md
  - Speed: speed.md
  - Development and tests: development.md
