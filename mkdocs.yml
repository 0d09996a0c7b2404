# The documentation site: `mkdocs build --strict` (scripts/test.sh runs it), `mkdocs serve` to
# read it at http://127.0.0.1:8001/.  The tutorials' code runs at build time (markdown-exec): a
# failing example, a broken link or a missing reference fails the build.
site_name: reachlab
site_description: Optimal control and inverse optimal control of arm reaching (Berret et al. 2011)
repo_name: reachlab
strict: true
dev_addr: 127.0.0.1:8001

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - tutorials/index.md
      - One optimal movement: tutorials/optimal-movement.md
      - Eight costs, five postures: tutorials/costs-and-postures.md
      - IOC on a synthetic subject: tutorials/ioc-synthetic.md
      - A synthetic study: tutorials/synthetic-study.md
      - Real reaches (UE-ADL): tutorials/real-data.md
      - Which experiment would tell?: design.md
  - How-to:
      - File formats: howto/formats.md
      - Markers, static trials, arms, axes: howto/markers.md
      - What an error means: howto/errors.md
  - Concepts:
      - The arm and its conventions: concepts/model.md
      - The direct OCP: concepts/ocp.md
      - Inverse optimal control: concepts/ioc.md
      - Motion analysis: concepts/motion-analysis.md
      - The paper's findings: paper_population.md
      - Provenance: provenance.md
  - The service:
      - service/index.md
      - Jobs and their outputs: service/jobs.md
      - HTTP API: service/api.md
  - API reference:
      - reference/index.md
      - reachlab.ocp: reference/ocp.md
      - reachlab.ioc: reference/ioc.md
      - reachlab.analysis: reference/analysis.md
      - reachlab.io: reference/io.md
      - reachlab.compare: reference/compare.md
      - reachlab.study: reference/study.md
  - Design notes: design-notes.md

theme:
  name: material
  custom_dir: docs/overrides
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
  font: false # no web fonts: the site works offline

hooks:
  - scripts/mkdocs_hooks.py

plugins:
  - search
  - markdown-exec
  - swagger-ui-tag
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # the docstrings are prose with Google-style sections here and there: a section the
            # parser finds odd (a module being rewritten) must not fail the strict build
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
              warnings: false
            show_root_heading: false
            show_root_toc_entry: false
            show_source: false
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            heading_level: 2
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.arithmatex:
      generic: true

extra_javascript:
  - assets/mathjax-config.js
  - assets/vendor/mathjax/tex-svg.js

extra_css:
  - assets/extra.css

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

exclude_docs: |
  overrides/
