# Two commands set everything up on a fresh machine with Python 3.11 and pip:
#   make demo   - create .venv if missing, install, run the paper's hexagon strike
#   make test   - the same set-up, then the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO_OUT ?= demo-out

export NUMBA_CACHE_DIR ?= $(CURDIR)/.venv/numba-cache
export GRANPLUG_CACHE_DIR ?= $(CURDIR)/.venv/granplug-cache

.PHONY: demo test install lint figures clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml examples/plugins/granplug-square/pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[test]" -e examples/plugins/granplug-square
	-$(BIN)/rerun analytics disable >/dev/null 2>&1
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/granplug run examples/hexagon_edge_strike.toml --out $(DEMO_OUT) --progress
	@echo "pictures: $(DEMO_OUT)/*.png   recording: $(DEMO_OUT)/hexagon_edge_strike.rrd"
	@echo "view the recording with: $(BIN)/rerun $(DEMO_OUT)/hexagon_edge_strike.rrd"

test: $(STAMP)
	$(BIN)/python -m pytest -q tests examples/plugins/granplug-square/tests

figures: $(STAMP)
	$(BIN)/python examples/paper/make_figures.py

lint: $(STAMP)
	$(BIN)/ruff check granplug plugins tests benchmarks examples
	$(BIN)/ruff format --check granplug plugins tests benchmarks examples

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache
