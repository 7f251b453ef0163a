site_name: coopnav
site_description: Observability-aware path planning for cooperating Dubins vehicles without GPS
docs_dir: docs
strict: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            heading_level: 3
            members_order: source
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Using coopnav:
      - The command: command.md
      - Scenario format: scenario.md
      - Outputs: outputs.md
      - Library use: library.md
      - API reference: api.md
  - The method:
      - The model: model.md
      - Planners: planners.md
      - Refinement: refinement.md
      - Filters: filters.md
      - Teams and beacons: teams.md
      - Air vehicles in 3-D: airplane.md
      - Real robots and the smoother: real-data.md
      - Sweeps: sweeps.md
      - Benchmark and Planner Arena: benchmark.md
      - OMPL messages: ompl-messages.md
  - Results:
      - results/index.md
      - The thesis, re-measured: results/thesis.md
      - Observability and consistency: results/observability.md
      - Filters and the initial heading: results/filters.md
      - Planners: results/planners.md
      - Refinement and convergence: results/refinement.md
      - "Near-optimal plans: the targets": results/targets.md
      - "Near-optimal plans: held-out seeds": results/targets_heldout.md
      - Time limits: results/time_limits.md
      - Teams, beacons and sweeps: results/teams.md
      - Real robots (MRCLAM): results/real_data.md
      - Airplanes, altimeter, vertical manoeuvres: results/air.md
      - rrt-cost on the airplane pair: results/air_tree.md
      - Speed and memory: results/speed.md
  - Developer guide:
      - developer/index.md
      - Extending coopnav: developer/extending.md
      - Parts and plug-ins: parts.md
      - Testing: developer/testing.md
      - OMPL 2.0.1 notes: developer/ompl-notes.md
