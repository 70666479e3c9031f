# Two entry points, both self-installing: `make run` and `make test`.
# They create (or reuse) the project's own virtual environment in .venv/
# with Python >= 3.12 (pyenv's 3.12.1 on the project's machines).
# `make docs` builds the documentation site into site/ (warnings are errors);
# `make reference` rewrites docs/case-reference.md from the case schema;
# `make lint` runs ruff (installs the dev tools: ruff, pre-commit);
# `make demos` runs the demos (demos/*.py) at full size and renders them into docs/demos/ (dev tools).
# `make results` rewrites every table in docs/results that tests/test_results_current.py checks
# (all but the benchmark and paper-figure tables its STALE_ELSEWHERE names), each script from
# fresh runs under runs/results/ (deleted first: no run of older code is reused). Commit first:
# a table written from uncommitted changes is not traceable, and the staleness test fails it.
# Each part ends by rewriting docs/results/measured.json (what every table measures, as it was when
# the table was written: benchmarks/results_manifest.py), which the staleness test reads.
# `make results-ci` is the cheaper part (the verification tables the tests pin against, the
# CI-sized stiff matrix, both solvers at their defaults on stiff cases, the nxi ladder, the
# accuracy studies, regularisation, sensitivities);
# `make results-long` the rest (the paper-resolution stiff matrix, the finest compare, the
# surface-closure study, the transport comparison, the calibration, the mixtures' cross-check and cost).
SHELL := /bin/bash
VENV  := .venv
STAMP := $(VENV)/.installed
DEV_STAMP := $(VENV)/.dev-installed
PYTHON ?= $(shell command -v python3.12 2>/dev/null || PYENV_VERSION=3.12.1 pyenv which python 2>/dev/null || command -v python3)
CASE ?= cases/default.yaml
# setuptools prints an informational note on every editable install ("be careful with folders named like
# your package"): not a warning about this project, so it is filtered out of the install's output
QUIET_INSTALL := PYTHONWARNINGS="ignore:Editable installation"

.PHONY: run test venv docs reference lint demos clean results results-ci results-long

venv: $(STAMP)

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 12), f"chutefem needs Python >= 3.12, found {sys.version.split()[0]} at {sys.executable}; set PYTHON=/path/to/python3.12"'
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(QUIET_INSTALL) $(VENV)/bin/python -m pip install --quiet -e ".[test]"
	@touch $(STAMP)

$(DEV_STAMP): $(STAMP)
	$(QUIET_INSTALL) $(VENV)/bin/python -m pip install --quiet -e ".[dev]"
	@touch $(DEV_STAMP)

run: $(STAMP)
	$(VENV)/bin/chutefem run $(CASE) --force  # the front door is re-runnable: it replaces its own previous result

test: $(STAMP)
	$(VENV)/bin/python -m pytest

docs: $(STAMP)
	$(VENV)/bin/mkdocs build --strict --site-dir site

reference: $(STAMP)
	$(VENV)/bin/python -m chutefem.casedoc docs/case-reference.md

lint: $(DEV_STAMP)
	$(VENV)/bin/ruff check .

demos: $(DEV_STAMP)
	$(VENV)/bin/python demos/render.py

RESULTS_RUNS := runs/results
PY := $(VENV)/bin/python

results: results-ci results-long

results-ci: $(STAMP)
	$(PY) benchmarks/verification.py
	rm -rf $(RESULTS_RUNS)/stiff_coarse $(RESULTS_RUNS)/stiff_accuracy
	$(PY) benchmarks/stiff_matrix.py --resolution coarse --root $(RESULTS_RUNS)/stiff_coarse
	$(PY) benchmarks/stiff_accuracy.py --runs $(RESULTS_RUNS)/stiff_accuracy
	$(PY) benchmarks/stiff_accuracy.py --runs $(RESULTS_RUNS)/stiff_accuracy --fem-set numerics.nx=63 \
	  --fem-set numerics.nxi=100 --table docs/results/stiff_accuracy_63x100.md
	$(PY) benchmarks/nxi_ladder.py
	$(PY) benchmarks/accuracy_studies.py --force
	$(PY) benchmarks/regularisation.py
	$(PY) postprocess/sensitivity_example.py
	$(PY) benchmarks/results_manifest.py

results-long: $(STAMP)
	rm -rf $(RESULTS_RUNS)/stiff_paper $(RESULTS_RUNS)/surface_closure $(RESULTS_RUNS)/transport \
	  $(RESULTS_RUNS)/calibration
	$(PY) benchmarks/stiff_matrix.py --resolution paper --root $(RESULTS_RUNS)/stiff_paper
	$(PY) benchmarks/finest_compare.py
	$(PY) postprocess/surface_closure.py --runs $(RESULTS_RUNS)/surface_closure
	$(PY) postprocess/transport_comparison.py --runs $(RESULTS_RUNS)/transport
	$(PY) postprocess/calibrate.py --a 0,0.05,0.1 --c 0.33,0.4,0.56,0.6,0.76,1,3 --jobs 1 \
	  --out $(RESULTS_RUNS)/calibration
	$(PY) benchmarks/mixture_crosscheck.py
	$(PY) benchmarks/mixture_bench.py
	$(PY) benchmarks/stiff_equal_accuracy.py --runs $(RESULTS_RUNS)/stiff_accuracy
	$(PY) benchmarks/results_manifest.py

clean:
	rm -rf $(VENV) runs site
