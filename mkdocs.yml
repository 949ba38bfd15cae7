site_name: pneumri
site_description: >-
  Pneumatic servo actuators with long transmission lines: plant, pressure observer and
  adaptive dynamic surface control (Rust core, Python API).
edit_uri: ""
strict: true
docs_dir: docs

nav:
  - Home: index.md
  - The model: model.md
  - Scenarios and metrics: scenarios.md
  - Controllers and extensions: controllers.md
  - Identification: identification.md
  - Commissioning: commissioning.md
  - Benchmark of rigs and references: benchmark.md
  - Fault flags and plausibility monitoring: plausibility.md
  - Embedding (C API): embedding.md
  - Speed (measured figures): benchmarks.md
  - Gymnasium environment: gym.md
  - Linear models (python-control): linearize.md
  - FMI co-simulation units: fmu.md
  - API reference:
      - pneumri: api/pneumri.md
      - pneumri.scenarios: api/scenarios.md
      - pneumri.sweep: api/sweep.md
      - pneumri.benchmark: api/benchmark.md
      - pneumri.tune: api/tune.md
      - pneumri.identification: api/identification.md
      - pneumri.commissioning: api/commission.md
      - pneumri.reproduce: api/reproduce.md

theme:
  name: mkdocs

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - fenced_code

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
