site_name: mastsway
docs_dir: docs
site_dir: site
strict: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Commands: commands.md
  - The mast family: masts.md
  - The catalogue of builds: catalogue.md
  - From a recording to parameters: workflow.md
  - The tuner and its security: tuner.md
  - Security on a shared machine: security.md
  - "Identification: parameter spaces": identification.md
  - Campaigns: campaigns.md
  - Scenarios: scenarios.md
  - Linear models, FMUs, shaping: export.md
  - The FMU: fmu.md
  - Active sway damping: control.md
  - What the results promise: guarantees.md
  - Input and output limits: input-and-output-limits.md
  - The model: model.md
  - Physics notes: physics-notes.md
  - Python API: api.md
  - API reference: reference.md
  - "Architecture: the typed case": architecture.md
  - Layout: layout.md
  - Speed: performance.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            docstring_style: sphinx
