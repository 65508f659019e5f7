# Quick start: `make demo` (set up, run the default scenario) and `make test` (set up, run the tests).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test setup
setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

demo: setup
	$(BIN)/flexlink modes scenarios/seed004_clamped_chain.toml
	$(BIN)/flexlink export scenarios/seed004_clamped_chain.toml -o seed004_clamped_chain.xml

test: setup
	$(BIN)/python -m pytest -q
