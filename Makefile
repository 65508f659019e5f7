# Quick start: `make demo` (set up, run the default scenario into a recording) and `make test`
# (set up, run the tests: ~5-13 minutes on 2 cores).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test setup remote-client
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

# the seed-004 PD as a C client of `flexlink serve` (docs/protocol.md); no FMA contraction, so
# its arithmetic is Python's, bit for bit
CC ?= cc
remote-client: examples/remote/pd_client

examples/remote/pd_client: examples/remote/pd_client.c
	$(CC) -O2 -std=c99 -Wall -Wextra -ffp-contract=off -o $@ $< -lm
