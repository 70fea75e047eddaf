site_name: nspi_sym
site_description: Task-hierarchical robot control with null-space projection and path-integral task controllers
docs_dir: docs
strict: true
validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Concepts:
      - The hierarchy: hierarchy.md
      - Derivations: derivations.md
      - The path integral: path_integral.md
      - iLQR: ilqr.md
      - MPPI: mppi.md
      - Robots: robots.md
      - Robots in contact: contacts.md
      - The Panda reaching past a wall: panda-reach.md
      - Solo12 reaching over a low obstacle: quadruped-reach.md
      - Talos reaching behind a wall: humanoid-reach.md
      - Controllers and plants: plants.md
      - Export to C: export.md
      - Presets: presets.md
      - Tuning: tuning.md
  - Results: results.md
  - Guarantees: guarantees.md
  - API reference: api.md
  - Contributing: contributing.md
hooks:
  - tools/mkdocs_hooks.py
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            show_submodules: false
