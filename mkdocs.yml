site_name: fosmc
site_description: H∞-based adaptive fractional-order sliding mode control of nonholonomic mobile robots (Kumar & Chaudhary 2025)
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

hooks:
  - tools/docs_hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
            filters: ["!^_"]

markdown_extensions:
  - admonition
  - def_list
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: true
      line_spans: __span
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - pymdownx.arithmatex:
      generic: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn

not_in_nav: |
  /source/**
  /report/table1.md

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Design: design.md
  - The paper's equations: equations.md
  - "Beyond the chart: full pose": pose.md
  - How-tos:
      - Your own controller: howto/own-controller.md
      - Your own robot and trajectory: howto/own-robot-trajectory.md
      - A study on a Dask cluster: howto/dask.md
      - The controller in your own 1 kHz loop: howto/own-loop.md
      - A real robot and MuJoCo: howto/real-robot.md
      - "gymnasium, python-control, plots and tables": howto/interop.md
  - Findings:
      - Reproducing the paper: reproduction.md
      - The report (snapshot): report/report.md
      - "Where the paper's pieces matter": regimes.md
      - "Against the standard methods": tournament.md
      - "The tournament (snapshot)": report/tournament/tournament.md
  - Reference:
      - Scenario keys: reference/scenario.md
      - Command line: reference/cli.md
      - "API: running": reference/api/running.md
      - "API: scenarios": reference/api/scenarios.md
      - "API: controllers": reference/api/controllers.md
      - "API: robot and plants": reference/api/model.md
      - "API: fractional operators and RBF": reference/api/operators.md
      - "API: references and disturbances": reference/api/signals.md
      - "API: metrics, plots, reports": reference/api/analysis.md
      - "API: studies": reference/api/studies.md
      - "API: compiled kernels": reference/api/kernels.md
      - "API: gymnasium, python-control, re-plotting": reference/api/interop.md
      - "API: more modules": reference/api/more.md
  - Changelog: changelog.md
