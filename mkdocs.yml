# `make docs` builds this site into build/site (mkdocs-material + mkdocstrings; docs/_hooks/pages.py
# generates the home page, one page per pipeline with its demo figures, and the API reference)
site_name: robopercept
site_description: Robot perception with one API and measured accuracy
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  _hooks/
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
markdown_extensions:
  - admonition
  - pymdownx.details
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
hooks:
  - docs/_hooks/pages.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            show_if_no_docstring: false
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
nav:
  - Home: index.md
  - Pipelines: pipelines/
  - Conventions: conventions.md
  - Measured accuracy: accuracy.md
  - Bad input: reliability.md
  - API reference: reference/
