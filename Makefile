# The two commands a newcomer types: `make demo` and `make test`.
# Each creates .venv if it is missing and (re)installs the project only when pyproject.toml changed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Property tests run derandomised (tests/conftest.py's `ci` profile), as in CI, so that `make test`
# gives the same result on every run; HYPOTHESIS_PROFILE=default searches afresh.
export HYPOTHESIS_PROFILE ?= ci

.PHONY: setup demo test test-slow test-all lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test,dev]"
	touch $(STAMP)

## Install, then compile and cache the numba kernels the README's quick start uses (once).
setup: $(STAMP)
	$(BIN)/python -m streamray_des.cli.compile_kernels > /dev/null

## The main job: the paper's tables regenerated from the model (quick: a small frame and few
## samples, report/report.md), then a Cornell-box render (out/cornell.png).
demo: $(STAMP)
	$(BIN)/streamray scenes
	$(BIN)/streamray reproduce --quick --out report
	$(BIN)/streamray render cornell --out out/cornell.png --radiance out/cornell.npy

## The default suite: every test not marked `slow`, on every core (pytest-xdist), then ruff,
## mypy and the import layers. `.venv/bin/python -m pytest -m "not slow"` runs it in one process.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto -m "not slow"
	$(MAKE) --no-print-directory lint

## The tests marked `slow`: end-to-end runs (whole experiments, the fidelity suite's larger
## machines, the documentation's examples). CI runs them after `make test`.
test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n auto -m slow

## Everything CI runs: the default suite and lint, then the slow tests.
test-all: test test-slow

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m pytest -q -p no:xdist -p no:cacheprovider tests/test_layers.py

clean:
	rm -rf $(VENV) out report .pytest_cache .mypy_cache .ruff_cache
