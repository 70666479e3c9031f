# Two entry points, both self-installing: `make run` and `make test`.
# They create (or reuse) the project's own virtual environment in .venv/
# with Python >= 3.12 (pyenv's 3.12.1 on the project's machines).
SHELL := /bin/bash
VENV  := .venv
STAMP := $(VENV)/.installed
PYTHON ?= $(shell command -v python3.12 2>/dev/null || PYENV_VERSION=3.12.1 pyenv which python 2>/dev/null || command -v python3)
CASE ?= cases/default.yaml

.PHONY: run test venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 12), f"chutefem needs Python >= 3.12, found {sys.version.split()[0]} at {sys.executable}; set PYTHON=/path/to/python3.12"'
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e ".[test]"
	@touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/chutefem run $(CASE) --force  # the front door is re-runnable: it replaces its own previous result

test: $(STAMP)
	$(VENV)/bin/python -m pytest

clean:
	rm -rf $(VENV) runs
