# Two commands do everything on a machine that has only python3: `make demo`, `make test`.
# `make docs` builds the documentation site into site/ (open site/index.html).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# The notebook tests save the executed notebooks here; the site renders these copies.
EXECUTED_NOTEBOOKS := build/notebooks

.PHONY: demo test docs lint clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev,docs]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m bgjax fit --out out/demo --force

# Two workers for the two cores the suite is sized for; whole files per worker, so a file's
# shared fixtures and compiled functions are built once.
# Then the strict build of the site, from the notebooks the suite has just executed.
test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	BGJAX_EXECUTED_NOTEBOOKS=$(EXECUTED_NOTEBOOKS) $(PY) -m pytest -q -n 2 --dist loadfile
	NO_MKDOCS_2_WARNING=1 BGJAX_EXECUTED_NOTEBOOKS=$(EXECUTED_NOTEBOOKS) $(PY) -m mkdocs build --strict --quiet

# Executes the notebooks (their tests, two at a time), then builds the site strictly.
docs: $(STAMP)
	BGJAX_EXECUTED_NOTEBOOKS=$(EXECUTED_NOTEBOOKS) $(PY) -m pytest -q -n 2 tests/test_notebooks.py
	NO_MKDOCS_2_WARNING=1 BGJAX_EXECUTED_NOTEBOOKS=$(EXECUTED_NOTEBOOKS) $(PY) -m mkdocs build --strict

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache site $(EXECUTED_NOTEBOOKS)
