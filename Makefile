# brachium: set-up, demo, tests, lint and benchmarks in a local virtual environment.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv browser demo test test-all lint bench clean

venv: $(STAMP)

# torch first, pinned to the CPU build: a plain `torch` (or stable-baselines3 pulling one in)
# would download a CUDA build of several GB. pyproject.toml itself states only the range.
TORCH  ?= torch==2.13.0

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install '$(TORCH)'
	$(BIN)/pip install -e '.[test,validate,rl,distributed]'
	touch $(STAMP)

# Chromium for the browser test of the comparison report (tests/test_report_browser.py):
# Debian's chromium and chromium-driver, installed where missing when running as root with
# apt-get; otherwise the test is skipped, and this says why.
browser:
	@if ! command -v chromium >/dev/null 2>&1 && [ ! -x /usr/bin/chromium ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y chromium \
	      chromium-driver; \
	  else \
	    echo "make browser: no chromium and not root with apt-get: install the packages" \
	      "chromium and chromium-driver, or tests/test_report_browser.py is skipped"; \
	  fi; \
	fi

demo: $(STAMP)
	$(BIN)/optimise-trajectory --out runs/demo

# the tests run on every core (pytest-xdist: -n auto); each test starts its own servers and
# writes only into its own temporary directory, so they can run side by side
test: $(STAMP) browser
	$(BIN)/python -m pytest -m "not slow" -q -n auto

test-all: $(STAMP) browser
	$(BIN)/python -m pytest -q -n auto

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/simulate.py
	$(BIN)/python benchmarks/ocp.py
	$(BIN)/python benchmarks/rl.py

clean:
	rm -rf $(VENV) runs .pytest_cache
