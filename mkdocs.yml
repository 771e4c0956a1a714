# The documentation site: `python scripts/build_docs.py OUT_DIR` (or `mkdocs build --strict`).
#
# Why MkDocs + Material + mkdocstrings[python]: mkdocstrings reads the docstrings with griffe,
# statically, from the source files, so the API pages import nothing of `workbench` (no cvxpy,
# no numpy, no solver) and need no running code; Material gives search and navigation. Every
# warning is an error (`strict`), so a broken link or a reference to a name that does not exist
# stops the build. Generated pages (the paper reproduction from paper_figures/, the examples
# gallery) are written by docs/hooks.py at build time, never typed.
site_name: Tube-MPC workbench
site_description: >-
  A research workbench reproducing "Delay-Robust Tube Model-Predictive Control for Six-DOF
  Spacecraft Rendezvous and Docking": invariant-set certificates with exact proofs, Tube-MPC,
  actuator delay, and the studies the paper leaves as future work.
docs_dir: docs
strict: true
use_directory_urls: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - search.highlight
    - content.code.copy
  palette:
    scheme: default

hooks:
  - docs/hooks.py

# docs/examples/README.md is the scripts' index on the repository browser; the site's gallery
# (examples.md) is generated from the scripts themselves. The hooks module is code, not a page.
exclude_docs: |
  /examples/README.md
  /hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # The docstrings are prose with maths, not Google/NumPy sections: render them as text.
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            members_order: source
            filters: ["!^_"]
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true
            show_if_no_docstring: false
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  # the docstrings write an optimum as X* and ξ*: "smart" emphasis never reads an intraword * as markup
  - pymdownx.betterem:
      smart_enable: all
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Running and reproducing: guide/running.md
      - Sets: guide/sets.md
      - Certificates and proofs: guide/certificates.md
      - Tubes: guide/tubes.md
      - MPC: guide/mpc.md
      - Delay: guide/delay.md
      - The nonlinear guarantee: guide/nonlinear.md
      - Studies and sweeps: guide/studies.md
      - Dask: guide/dask.md
  - Examples: examples.md
  - Paper:
      - Reproduction (generated): paper-reproduction.md
      - How the paper is read: paper_reading.md
      - Units of the tables: units.md
  - API reference:
      - api/index.md
      - Tube design and MPC: api/control.md
      - Closed loop: api/simulation.md
      - Sets: api/sets.md
      - Certificates: api/certificates.md
      - Delay: api/delay.md
      - Synthesis: api/synthesis.md
      - Sweeps and studies: api/sweep.md
      - Utilities: api/utilities.md
      - Spacecraft layer: api/spacecraft.md
      - Paper layer: api/paper.md
  - About these docs: about.md
