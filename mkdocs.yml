# The documentation site: `mkdocs serve` (local preview), `mkdocs build --strict` (CI; a broken
# link, reference or docstring fails it). Needs the `docs` extra: pip install -e ".[docs]".
site_name: jaxspline
site_description: Smooth, differentiable spline trajectories on Euclidean spaces, Lie groups and spheres, in JAX.
docs_dir: docs
exclude_docs: |
  notebooks/execute.py
strict: true
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
extra_javascript:
  - https://unpkg.com/katex@0/dist/katex.min.js
  - https://unpkg.com/katex@0/dist/contrib/auto-render.min.js
  - javascripts/katex.js
extra_css:
  - https://unpkg.com/katex@0/dist/katex.min.css
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
  - mkdocs-jupyter:
      execute: false
      include: ["*.ipynb"]
      include_source: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The two-step construction: two-step.md
      - Manifolds and conventions: manifolds.md
      - Derivatives: derivatives.md
      - Objectives and tuning: tuning.md
      - Performance: performance.md
      - Numerical guarantees: guarantees.md
      - Command line and file formats: cli.md
  - API reference:
      - jaxspline: api/jaxspline.md
      - jaxspline.manifolds: api/manifolds.md
      - jaxspline.io: api/io.md
  - Notebooks:
      - Overview: notebooks.md
      - Euclidean spaces: notebooks/01_euclidean.ipynb
      - Rigid bodies: notebooks/02_rigid_body.ipynb
      - Spheres: notebooks/03_sphere.ipynb
      - Tuning: notebooks/04_tuning.ipynb
      - Batched trajectories: notebooks/05_batched_trajectories.ipynb
      - Fitting and retiming: notebooks/06_fitting_and_retiming.ipynb
  - Benchmarks: benchmarks/README.md
