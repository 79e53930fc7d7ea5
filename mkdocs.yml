# The documentation site: `mkdocs serve` (live) or `mkdocs build --strict` (tests/test_docs.py).
site_name: twin
site_description: A digital twin of a large shaking-table facility, on Pinocchio.
docs_dir: docs
strict: true
exclude_docs: |
  generate.py
  hooks.py
  generated/
  notebooks/.ipynb_checkpoints/
hooks:
  - docs/hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      base_path: [docs]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            # The docstrings write parameters as "name : meaning [unit]", often without a type, and
            # some list several on a line: no warnings for those, every other one fails the build.
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model and its conventions: model.md
  - Guides:
      - Simulate and limit checks: guides/simulate.md
      - Planning a test (twin check): guides/planning.md
      - The servo-hydraulic drive: guides/servo.md
      - "A second table: the LNEC ST1D": guides/second_table.md
      - Specimens: guides/specimens.md
      - Modes and frequency response: guides/modes.md
      - Drive-signal iteration: guides/compensation.md
      - "The twin as an FMU (co-simulation)": guides/fmu.md
      - Estimation: guides/estimation.md
      - "Measured tests: commands, FRFs, comparison": guides/measured_tests.md
      - The live twin: guides/live.md
      - "The live twin: look-ahead and alarms": guides/live_forecast.md
      - "The live twin: dashboard": guides/live_dashboard.md
      - "A lab's data (TDMS, HDF5, MATLAB) and HDF5 results": guides/lab_data.md
      - "Identification: the loop from its characterisation test": guides/identify.md
      - Calibration and sweeps: guides/calibration.md
      - Visualisation: guides/visualisation.md
      - Energy audit: guides/energy.md
  - CLI reference: cli.md
  - Validation: validation.md
  - Benchmarks: benchmarks.md
  - Known limits: limits.md
  - Layout: layout.md
  - API reference:
      - twin: api/twin.md
      - Coordinates, channels, units: api/vocabulary.md
      - Facility: api/facility.md
      - Simulation and results: api/simulation.md
      - Records: api/records.md
      - Drives and the servo: api/drive.md
      - Analysis: api/analysis.md
      - Estimation: api/estimation.md
      - The live twin: api/live.md
      - Specimens: api/specimens.md
      - Visualisation: api/viz.md
      - The FMU: api/fmu.md
      - Paper and reference models: api/analytic.md
  - Tutorials:
      - Cross-validation: notebooks/01_cross_validation.ipynb
      - The design model: notebooks/02_design_model.ipynb
      - The EUCENTRE case: notebooks/03_eucentre_case.ipynb
      - Visualisation: notebooks/04_visualisation.ipynb
      - Calibration: notebooks/05_calibration.ipynb
      - The servo drive: notebooks/06_servo.ipynb
      - Specimens: notebooks/07_specimens.ipynb
      - Drive-signal iteration: notebooks/08_compensation.ipynb
      - Estimation: notebooks/09_estimation.ipynb
      - A live rehearsal: notebooks/10_live_rehearsal.ipynb
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
