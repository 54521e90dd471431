# The two commands of the README. Both create .venv on first use and install the package into it.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: test test-fast train lint install browser

$(BIN)/python:
	$(PY) -m venv $(VENV)

install: $(BIN)/python
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[test,train,notebooks,deploy,interop,viewer,wandb]"

# tests/test_web_viewer.py opens the browser viewer in a headless Chromium. Where there is none,
# as root with apt-get (a Debian or Ubuntu CI machine) install it; elsewhere, or if that fails,
# say so: that one test then skips with the reason, the rest of the suite runs.
browser:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	  command -v google-chrome >/dev/null 2>&1 || \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "make: installing chromium for tests/test_web_viewer.py"; \
	    { apt-get install -y -qq chromium >/dev/null 2>&1 || \
	      { apt-get update -qq && apt-get install -y -qq chromium >/dev/null; }; } || \
	    echo "make: could not install chromium: the browser test of the web viewer will skip"; \
	  else \
	    echo "make: no chromium (apt-get install chromium): the browser test of the web viewer will skip"; \
	  fi

# Lint, then the whole test suite (notebooks included), CPU only.
test: install browser
	$(BIN)/ruff check jaxloco tests examples bench
	JAX_PLATFORMS=cpu $(BIN)/python -m pytest -q -n 2

# The edit loop: lint, then the suite less the tests marked slow (MJX environments, training
# loops, notebooks, example scripts end to end; tests/conftest.py). A few minutes on 2 cores.
test-fast: install
	$(BIN)/ruff check jaxloco tests examples bench
	JAX_PLATFORMS=cpu $(BIN)/python -m pytest -q -n 2 -m "not slow"

# The main job: a small training run that works on a CPU by default.
train: install
	$(BIN)/python examples/train.py

lint: install
	$(BIN)/ruff check jaxloco tests examples bench
