site_name: rotorjax
site_description: A differentiable JAX model of a rotor-casing system under axial load and radial rub
docs_dir: docs
exclude_docs: |
  *.py
strict: true
validation:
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
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/brightness-4, name: Light mode}

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: "¤"
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

extra_javascript:
  - javascripts/katex.js
  - https://unpkg.com/katex@0.16/dist/katex.min.js
  - https://unpkg.com/katex@0.16/dist/contrib/auto-render.min.js
extra_css:
  - https://unpkg.com/katex@0.16/dist/katex.min.css

hooks:
  - docs/_hooks.py

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]  # the Examples: docs/_hooks.py adds them
      execute: false  # docs/_hooks.py executes them once, in a scratch folder
      include_source: true
      cache: false  # no .cache/ folder in the repository
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - docs/_griffe.py:RuntimeDefaults
              - docs/_griffe.py:FieldsInTheClassDocstring
            show_labels: false
            docstring_style: null
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            show_if_no_docstring: true
            members_order: source
            heading_level: 3
            filters: ["!^_"]

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model: model.md
  - How-to guides:
      - A speed sweep: guides/speed-sweep.md
      - A grid at scale: guides/grid-at-scale.md
      - Sensitivities: guides/sensitivities.md
      - Calibration to a curve: guides/calibration.md
      - Continuation and bifurcation points: guides/continuation.md
      - Basins: guides/basins.md
      - GPU: guides/gpu.md
  - API reference:
      - Model: api/model.md
      - Solve: api/solve.md
      - Analyse: api/analyse.md
      - Continuation and basins: api/continuation-basins.md
      - Studies at scale: api/scale.md
      - Plots: api/plots.md
      - Equations: api/equations.md
  - Examples:
      - The model and its contact law: examples/01_model_and_contact.ipynb
      - Bifurcation and classification: examples/02_bifurcation_and_classification.ipynb
      - Coating and support: examples/03_coating_and_support.ipynb
      - Basins: examples/04_basins.ipynb
  - CLI reference: cli.md
  - Reproduction: reproduction.md
  - Benchmarks: benchmarks.md
