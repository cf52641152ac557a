site_name: stagelab
site_description: Model, simulate, design and control precision linear stages with offset drives ([Cho2022], [Pechgraber2025]).
repo_url: ""
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false
theme:
  name: mkdocs
  navigation_depth: 3
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
  - admonition
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            show_signature_annotations: false
            separate_signature: true
            merge_init_into_class: true
            docstring_section_style: table
nav:
  - Getting started: index.md
  - Nomenclature: nomenclature.md
  - "[Cho2022] LM-guide stage model": lmstage.md
  - "[Cho2022] design studies": studies.md
  - "[Pechgraber2025] dual-stage model": dualstage.md
  - "[Pechgraber2025] control": control.md
  - "[Pechgraber2025] robustness": robustness.md
  - "[Pechgraber2025] simulation": simulation.md
  - "[Pechgraber2025] identification": identification.md
  - Examples: examples.md
  - Reports: reports.md
  - Validation: validation.md
  - Web app: app.md
  - Errata: errata.md
  - Architecture: architecture.md
  - Performance: performance.md
  - API reference:
      - Stage files, units, errors: api/foundation.md
      - "stagelab.lmstage": api/lmstage.md
      - "stagelab.dualstage": api/dualstage.md
      - "stagelab.control": api/control.md
      - Simulation: api/simulation.md
      - Identification: api/identification.md
      - Friction, signals, sweeps: api/shared.md
      - Figures: api/plots.md
      - Reproductions and reports: api/report.md
hooks:
  - scripts/mkdocs_hooks.py
