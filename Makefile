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

# codac (the SIVIA reference) lives in its own venv: importing it switches the whole
# process to upward rounding, so it never shares a process with robustpiezo.
CODAC_VENV := .venv-codac

$(CODAC_VENV)/bin/python:
	$(PYTHON) -m venv $(CODAC_VENV)
	$(CODAC_VENV)/bin/python -m pip install --quiet 'codac>=2.1,<2.2'

bench: $(VENV)/.installed-test $(CODAC_VENV)/bin/python
	$(BIN)/python benchmarks/bench_kernel.py
	$(BIN)/python benchmarks/bench_bounds.py
	$(BIN)/python benchmarks/bench_sivia.py --codac-python $(CODAC_VENV)/bin/python --timeout 120

clean:
	rm -rf $(VENV) $(CODAC_VENV) build *.egg-info
