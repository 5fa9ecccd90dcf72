# The two set-up commands of the README: `make demo` and `make test`.
# Each creates .venv when it is missing and (re)installs the package into it
# when pyproject.toml changed, so both work on a fresh clone.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint docs clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# Until the renderer lands: check every shipped shader and print its declarations.
demo: $(STAMP)
	$(VENV)/bin/shadie check --summary shaders/*.py

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check shadie_ti tests

# Regenerate the generated parts of docs/language.md (builtins and diagnostics).
docs: $(STAMP)
	$(PY) -m shadie_ti.docs docs/language.md

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
