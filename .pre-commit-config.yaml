# pre-commit install   (after: pip install -e ".[dev]", or `make lint` once)
# Local hooks with the tools of the project's own environment: the versions pinned in
# pyproject.toml, and nothing fetched at commit time.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types: [python]
      - id: case-reference
        name: docs/case-reference.md matches the case schema
        entry: python -m chutefem.casedoc docs/case-reference.md
        language: system
        files: ^chutefem/config\.py$
        pass_filenames: false
      - id: no-machine-paths
        name: no absolute machine paths
        # bracketed letters: the pattern must not match this file itself
        entry: "(/[t]mp/|/[r]oot/|/[h]ome/|\\.\\./[s]hared)"
        language: pygrep
