site_name: bapp
site_description: Behavior-Adaptive Path Planning for multi-robot hazard mapping
repo_name: bapp
docs_dir: docs
site_dir: outputs/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Configuration and sweeps: configuration.md
  - Results and plotting: results.md
  - Figures and the report: figures.md
  - Decided verdicts: verdicts.md
  - The claims atlas: atlas.md
  - The model: model.md
  - Extending bapp: extending.md
  - A learning environment: env.md
  - Clusters: clusters.md
  - Findings: findings.md
  - Performance: performance.md
  - API reference: api.md
  - Changelog: changelog.md
