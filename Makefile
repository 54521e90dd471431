# The two commands of the README. Both create .venv on first use and install the package into it.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: test train lint install

$(BIN)/python:
	$(PY) -m venv $(VENV)

install: $(BIN)/python
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[test,train,notebooks,deploy,interop,viewer]"

# Lint, then the whole test suite (notebooks included), CPU only.
test: install
	$(BIN)/ruff check jaxloco tests examples bench
	JAX_PLATFORMS=cpu $(BIN)/python -m pytest -q -n 2

# The main job: a small training run that works on a CPU by default.
train: install
	$(BIN)/python examples/train.py

lint: install
	$(BIN)/ruff check jaxloco tests examples bench
