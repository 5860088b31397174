site_name: pivot-nav
site_description: PIVOT (Physically Informed Vision-Language Off-Road Traversability) for LiDAR field robots
repo_name: pivot-nav
docs_dir: docs
site_dir: site
strict: true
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
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: false
            merge_init_into_class: true
            warn_unknown_params: false
not_in_nav: |
  views/README.md
  results.intro.md
  benchmarks.intro.md
nav:
  - Home: index.md
  - Everyday use: usage.md
  - Navigation: navigation.md
  - The local map: localmap.md
  - Calibration: calibration.md
  - The simulator: simulator.md
  - Results: results.md
  - Benchmarks: benchmarks.md
  - On a robot (ROS 2): ros.md
  - Point-cloud formats: formats.md
  - Development: development.md
  - API reference: api.md
