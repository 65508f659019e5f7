# Quick start: `make demo` (set up, run the default scenario into a recording) and `make test`
# (set up, run the tests).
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
	mkdir -p out
	$(BIN)/flexlink run scenarios/seed004_single_link_pd_chain.toml --save out/seed004_single_link_pd.rrd

test: setup
	$(BIN)/python -m pytest -q
