# Two entry points: `make demo` and `make test`. Both bootstrap .venv first and
# are quick when it is already installed (a stamp file tracks pyproject.toml).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint contracts pytest install clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[plot,bench,dev]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/trajopt demo

lint: $(STAMP)
	$(BIN)/ruff check trajopt sampling tests examples

contracts: $(STAMP)
	$(BIN)/lint-imports

pytest: $(STAMP)
	$(BIN)/python -m pytest

test: lint contracts pytest

clean:
	rm -rf $(VENV) trajopt-out .pytest_cache .ruff_cache

# The Drake peer of `trajopt bench smoothing` (not part of `make test`): Drake's wheels need
# Python >= 3.12, so it gets its own venv, used as a subprocess (trajopt/bench/drake_peer.py).
PYTHON312 ?= $(shell command -v python3.12 >/dev/null 2>&1 && python3.12 -c 'import sys' >/dev/null 2>&1 && echo python3.12 || (ls -d $$HOME/.pyenv/versions/3.12*/bin/python3.12 2>/dev/null | tail -n 1))
DRAKE_VENV := .venv-drake

.PHONY: drake-env
drake-env: $(DRAKE_VENV)/.installed-stamp

$(DRAKE_VENV)/.installed-stamp:
	@test -n "$(PYTHON312)" || { echo "drake-env: needs python3.12 (set PYTHON312=/path/to/python3.12)"; exit 1; }
	$(PYTHON312) -m venv $(DRAKE_VENV)
	$(DRAKE_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(DRAKE_VENV)/bin/python -m pip install --quiet drake numpy
	$(DRAKE_VENV)/bin/python -c "import pydrake.all; print('drake-env: pydrake', pydrake.__file__)"
	touch $@
