# The docs site: `python -m pip install -e ".[docs]"`, then `mkdocs serve` (or
# `mkdocs build --strict`, as tests/test_docs_site.py does).  Why MkDocs: docs/index.md.
site_name: Passive-arm twin
site_description: MuJoCo digital twin of the passive-jointed two-link arm
docs_dir: docs
site_dir: site
# The command-line reference (reference/cli.md) is generated from the parser at build time.
hooks:
  - docs/hooks.py
exclude_docs: |
  *.py
  __pycache__/

# Warnings are errors under --strict: a link to a page or an anchor that does not exist, a
# page left out of the nav, an absolute link.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn

theme:
  name: material
  # no web fonts: the site reads offline, as it is built
  font: false
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.suggest
    - toc.follow
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            # twin.controllers is the folder controllers/ (docs/api_layout.py)
            extensions:
              - docs/api_layout.py:TwinLayout
            docstring_style: google
            # types are in the signatures, not repeated in the docstrings
            docstring_options:
              warn_missing_types: false
              # "Returns: The :class:`SimResult`." is a description, not a name
              returns_named_value: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Getting started:
      - Home: index.md
      - Installing and testing: install.md
      - What the twin does: features.md
      - Results: results.md
      - The paper's claims: claims.md
  - Tutorials:
      - Your first controller: tutorials/first-controller.md
      - Robustness of a controller: tutorials/robustness.md
      - Calibrate the twin against your rig: tutorials/calibrate.md
      - Sweeps on Ray: tutorials/ray.md
  - Guides:
      - Commands: commands.md
      - Writing a controller: controllers.md
      - From Python: python.md
      - Sweeps: sweeps.md
      - The scorecard: score.md
      - Sweeps on Ray: ray.md
      - Rig logs: rig-logs.md
      - Replay and calibration: calibration.md
      - The plant file: plant-file.md
      - Arm descriptions: arms.md
      - Software in the loop: sil.md
      - Learning: learning.md
      - Faults and loop timing: faults.md
      - Recordings: recordings.md
  - Reference:
      - Command line: reference/cli.md
      - Python API:
          - Overview: reference/api/index.md
          - twin (root): reference/api/twin.md
          - Controllers: reference/api/controllers.md
          - Plant: reference/api/plant.md
          - Rig: reference/api/rig.md
          - Scenarios: reference/api/scenarios.md
          - Gymnasium: reference/api/gym.md
          - Sweeps and score: reference/api/sweeps.md
          - Software in the loop: reference/api/sil.md
      - Modelling assumptions: assumptions.md
      - Performance: performance.md
      - Layout: layout.md
      - Results pinned to the bit: pinning.md
      - Changes: changes.md
