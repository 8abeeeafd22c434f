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
