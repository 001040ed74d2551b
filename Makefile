# brachium: set-up, demo, tests, lint and benchmarks in a local virtual environment.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv demo test test-all lint bench clean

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

demo: $(STAMP)
	$(BIN)/optimise-trajectory --out runs/demo

test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow" -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/simulate.py
	$(BIN)/python benchmarks/ocp.py
	$(BIN)/python benchmarks/rl.py

clean:
	rm -rf $(VENV) runs .pytest_cache
