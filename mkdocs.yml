# The documentation site: `make docs` builds it into site/ (open site/index.html).
# `make test` builds it with --strict: a broken cross-reference, a public name of
# bgjax/__init__.py without a docstring or without a reference entry, a notebook without an
# up-to-date executed copy, or any other warning fails the build (docs/hooks/bgjax_docs.py).
site_name: bgjax
site_description: Differentiable vehicle ride dynamics in JAX, by the bond-graph junction-structure method.
docs_dir: docs
site_dir: site
# Opened from disk as well as served: every link is a file.
use_directory_urls: false
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
      accent: indigo

hooks:
  - docs/hooks/bgjax_docs.py

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
      toc_depth: 3
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.details

plugins:
  - search
  - autorefs
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false  # rendered from the executed copies (docs/hooks/bgjax_docs.py)
      allow_errors: false
      cache: false
      include_source: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: null  # the docstrings are Markdown (diffrax's convention)
            extensions:
              - docs/hooks/griffe_equinox.py
            heading_level: 3
            show_root_heading: true
            show_root_full_path: true
            show_root_toc_entry: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_source: false
            show_bases: false
            show_signature: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            line_length: 88
            members_order: source
            inherited_members: false
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
            scoped_crossrefs: true
            relative_crossrefs: true

nav:
  - Getting started: index.md
  - Layers:
      - Kinematics: kinematics.md
      - Junction structures: junction.md
      - Models: models.md
      - Roads: roads.md
      - Simulation: simulation.md
      - Metrics: metrics.md
      - Identification: identification.md
      - Design: design.md
  - Files:
      - Ride data: ride-data.md
      - Vehicle files: vehicle-files.md
  - Command line: cli.md
  - Experiments and performance: experiments.md
  - Notebooks:
      - notebooks/01_mechanism_loops.ipynb
      - notebooks/02_ride_simulation.ipynb
      - notebooks/03_identification.ipynb
      - notebooks/04_design.ipynb
      - notebooks/05_geometry_design.ipynb
      - notebooks/06_spectral_ride.ipynb
