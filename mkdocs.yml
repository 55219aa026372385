site_name: pcbf_rt
site_description: A real-time safety filter with parametrized control barrier functions (PCBF-QP)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true
validation:
  # pages cite the repository's source files and results (pcbf_rt/…, benchmarks/…,
  # examples/…), which live outside the site; links between pages are still checked
  links:
    not_found: info
    unrecognized_links: info
    absolute_links: info
nav:
  - Getting started: index.md
  - Writing your own problem: guide.md
  - Sample-exact rows and margins: sampled.md
  - Choosing μ, α, γ and dt: tuning.md
  - Backends and engines: native.md
  - C export: export.md
  - LMI constraints: lmi.md
  - High-order PCBFs: hocbf.md
  - Lie-group and auxiliary parameters: rover.md
  - CLI and config reference: cli.md
  - Validation sweeps: sweeps.md
  - Benchmarks: benchmarks.md
  - Design notes: design.md
  - API reference:
      - SafetyFilter: api/filter.md
      - Symbolic models: api/model.md
      - Records and statuses: api/record.md
      - Closed loops: api/stepper.md
      - Callable problems: api/problem.md
      - Errors: api/errors.md
