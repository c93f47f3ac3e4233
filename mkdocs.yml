site_name: verimpc
site_description: Safe, cost-aware predictive control under unknown state-dependent disturbances
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: false
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - Boxes and the southeast order: concepts/boxes.md
      - Decomposition functions: concepts/decomposition.md
      - Embedding systems and tubes: concepts/embedding.md
      - GP disturbance bounds: concepts/gp-bounds.md
      - Reachable-set MPC: concepts/mpc.md
      - Algorithms 1-3: concepts/algorithms.md
      - Theorem 2: concepts/theorem2.md
      - The checks: concepts/checks.md
  - Where this differs from the paper: differences.md
  - Glossary: glossary.md
  - Table 1 explained: table1/index.md
  - Reference:
      - Case-study parameters: reference/case_studies.md
      - The ref. [10] case studies: reference/ref10_case_studies.md
      - Command line: reference/cli.md
  - API:
      - api/index.md
      - Boxes, backend, decomposition: api/core.md
      - Systems and tubes: api/reach.md
      - Automatic decomposition: api/auto.md
      - GP disturbance model: api/gp.md
      - MPC: api/mpc.md
      - Algorithms: api/algorithms.md
      - Scalar setting (Theorem 2): api/scalar.md
      - Models: api/models.md
      - Experiments: api/experiments.md
      - Plotting: api/plotting.md
      - Checks (proofs_checks): api/proofs_checks.md
