# The docs site: `mkdocs serve` to read it locally, `mkdocs build --strict` as CI does
# (tests/test_docs.py), so that a broken link or a stale API name fails the build.
# MkDocs + Material, not Sphinx + MyST: the pages are plain Markdown that GitHub renders
# too (README links into docs/ work without the site), the generated reference pages are
# Markdown tables written by evgym.docgen, and mkdocstrings renders the API from the
# docstrings without an autodoc/RST toolchain.
site_name: evgym
site_description: Gymnasium and PettingZoo environments for vehicle energy management
docs_dir: docs
strict: true
exclude_docs: |
  make_figures.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    primary: teal
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            show_signature_annotations: false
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
  - Set-up: setup.md
  - What is there: what-is-there.md
  - Tutorials:
      - Train PPO on the Volt, compare with DP: tutorials/train-ppo-volt.md
      - Write and register an agent: tutorials/custom-agent.md
      - Your own speed trace and vehicle: tutorials/own-trace-and-vehicle.md
      - Diagnose your own logs: tutorials/diagnose-logs.md
      - Train the platoon: tutorials/train-platoon.md
  - Environments:
      - BoltBEV-v0: envs/BoltBEV-v0.md
      - Bolt2Speed-v0: envs/Bolt2Speed-v0.md
      - VoltPHEV-v0: envs/VoltPHEV-v0.md
      - platoon_v0: envs/platoon_v0.md
      - Real trips (BEV envs on measured routes): envs/real-trips.md
  - Vehicles: vehicles.md
  - Command line: cli.md
  - Python API: api.md
  - Studies:
      - Bolt energy, range and its sensitivity: studies/bev-energy.md
      - Two-speed Bolt, first-gear ratio: studies/bolt2-ratio.md
      - Volt Gen II: studies/volt.md
      - BMW i3 on 29 measured trips: studies/bmw-i3.md
      - Agents against DP (ECMS, PPO presets): studies/agents.md
      - Dynamic programming: dp.md
      - Throughput: studies/throughput.md
      - Platoon: studies/platoon.md
      - Discrepancy examples: studies/discrepancy-examples.md
  - Scaling out on Ray: scaling.md
  - Discrepancy workflow: discrepancy.md
  - Physics and sources: physics.md
  - Design: design.md
