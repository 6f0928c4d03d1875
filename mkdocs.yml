# The documentation site: `mkdocs build --strict` (tests/test_docs.py builds it
# into a temporary folder on every test run; `mkdocs serve` to browse it).
site_name: vivenv
site_description: >-
  Vortex-induced vibration of a viscoelastic beam with a tuned mass damper: a verified
  Galerkin simulator and Gymnasium environments for passive, semi-active and active control.
docs_dir: docs
site_dir: site  # only for `mkdocs serve` / a manual build; the test builds elsewhere
strict: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py  # figures and data under results/ (outside docs_dir) into the site

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:  # the README's commands and headline table, one source
      base_path: [!relative $config_dir]
      check_paths: true

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]

nav:
  - Home: index.md
  - Getting started:
      - Quick start: quickstart.md
      - Training and tuning: training.md
  - Results:
      - The main job: results.md
      - How good can control get: optimality.md
      - Robustness: robustness.md
      - Devices (MR damper, variable stiffness): devices.md
      - Gallery: gallery.md
      - Performance: performance.md
  - How it works:
      - Layout: layout.md
      - Model: model.md
      - Design: design.md
      - Evaluation protocol: evaluation.md
      - Cluster: cluster.md
  - API reference:
      - vivenv: api/vivenv.md
      - vivenv.physics: api/physics.md
      - vivenv.envs: api/envs.md
      - vivenv.wrappers: api/wrappers.md
      - vivenv.vector: api/vector.md
      - vivenv.diff: api/diff.md
      - agents: api/agents.md
      - agents.registry: api/agents_registry.md
      - agents.control: api/agents_control.md
      - agents.references: api/agents_references.md
      - agents.training: api/agents_training.md
      - agents.evaluation: api/agents_evaluation.md
      - agents.tune: api/agents_tune.md
      - agents.common: api/agents_common.md
