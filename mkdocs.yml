# The documentation site: `bash scripts/docs.sh` serves it, `bash scripts/docs.sh build` builds
# it with warnings as errors (as CI does).
site_name: grasp_bench
site_description: Reproducible datasets, reference baselines and a scoring harness for 6-DoF grasping from single-view point clouds.
docs_dir: docs
site_dir: outputs/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
hooks:
  - docs/site_hooks/outside_files.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - mkdocs-click
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_source: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
nav:
  - Home: index.md
  - Install: install.md
  - Workflows:
      - Generate a dataset: workflows/generate.md
      - Train a model of your own: workflows/own-model.md
      - Score predictions: workflows/score.md
      - Import your meshes: workflows/import-meshes.md
      - Publish and cite: workflows/publish.md
  - Stages:
      - Architecture: ARCHITECTURE.md
      - Objects: stages/objects.md
      - Simulation and the grasp trial: stages/simulation.md
      - Sensing: stages/sensing.md
      - Labelling: stages/labelling.md
      - Data: stages/data.md
      - Clutter scenes: stages/clutter.md
      - In the loop: stages/loop.md
      - Generalisation tracks: stages/tracks.md
      - Scoring: stages/scoring.md
      - Baselines: stages/baselines.md
  - Reference:
      - Command line: reference/cli.md
      - Python API: reference/api.md
      - Dataset schema: SCHEMA.md
      - The physics trial: PHYSICS_TRIAL.md
      - The labeller's tuning: LABELLER.md
      - Catalogue files: catalogue/README.md
  - Results:
      - Leaderboard: leaderboard/LEADERBOARD.md
      - Measurements:
          - measurements/index.md
          - measurements/2026-12-25-speed.md
          - measurements/2026-12-25-tracks.md
          - measurements/2026-12-25-loop-references.md
          - measurements/2026-12-22-loop-baselines.md
          - measurements/2026-12-22-loop.md
          - measurements/2026-12-22-clutter.md
          - measurements/2026-12-22-seed-robustness.md
          - measurements/2026-12-21-thesis-1.5.0-baselines.md
          - measurements/2026-12-21-speed.md
          - measurements/2026-12-21-small-baselines.md
          - measurements/2026-12-21-references.md
          - measurements/2026-12-21-labels-and-physics.md
          - measurements/2026-12-21-cpu-dependence.md
          - measurements/2026-12-18-thesis-1.4.0-baselines.md
          - measurements/2026-12-18-real-scans.md
          - measurements/2026-12-16-graspcaps-choices.md
          - measurements/2026-12-13-capture-rates.md
  - Changelog: changelog.md
