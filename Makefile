# Two commands do all the set-up on a fresh clone:
#   make demo   creates .venv, installs robustpiezo, runs the main job
#   make test   installs the test extras into .venv and runs the whole test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
# crlibm (needed by pyinterval) imports distutils.command.upload in its setup.py,
# which current setuptools no longer provides; the stdlib copy (Python < 3.12) has it.
export SETUPTOOLS_USE_DISTUTILS := stdlib
export MPLBACKEND := Agg

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed-demo: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[reference]'
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

demo: $(VENV)/.installed-demo
	$(BIN)/robustpiezo --version
	$(BIN)/robustpiezo demo
	$(BIN)/robustpiezo paper --out out/paper

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest

lint: $(VENV)/.installed-test
	$(BIN)/ruff check robustpiezo tests benchmarks examples

bench: $(VENV)/.installed-test
	$(BIN)/python benchmarks/bench_kernel.py

clean:
	rm -rf $(VENV) build *.egg-info
