# The documentation site: `make docs` builds it into site/ with warnings as errors
# (tests/test_docs.py builds it too). Theme: MkDocs' own readthedocs theme: a navigation sidebar
# and offline search with no theme package to install or keep up with (Material for MkDocs
# announces its end of life for 2027), and its assets ship with MkDocs, so a built site needs
# no network.
site_name: chutefem
site_description: Steady 2D finite-element solver for dense binary granular chute flows
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false  # the site also works opened from disk (file://)

theme:
  name: readthedocs
  navigation_depth: 3
  highlightjs: false  # it would load highlight.js from a CDN; the code blocks here are shell and YAML

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

# docs/results/ holds the tables the scripts write; pages include them (snippets), so they are not
# pages of their own. docs/figures is a link to postprocess/figures (the scripts write the PNGs there).
exclude_docs: |
  results/
  figures/*.csv
  figures/*.md

markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.snippets:
      base_path: [docs]
      check_paths: true
  - pymdownx.superfences

nav:
  - Home: index.md
  - Using chutefem:
      - Commands and outputs: usage.md
      - Case files: case-files.md
      - Case-file reference: case-reference.md
      - Python API: api.md
      - Sensitivities and calibration: sensitivity.md
  - Demos:
      - The default case: demos/default_case.md
      - A sweep and its regime plot: demos/sweep.md
      - Sensitivities and calibration: demos/sensitivities.md
      - FEM against marching: demos/fem_vs_marching.md
  - The model: model.md
  - Numerics:
      - The solvers: numerics.md
      - The receding free surface: surface-closure.md
  - Results:
      - Verification: verification.md
      - Accuracy and cost: accuracy-and-cost.md
      - Benchmarks: benchmarks.md
      - Stiff and extreme cases: stiff-cases.md
      - The paper's figures: paper-figures.md
  - Development:
      - Design notes: design-notes.md
