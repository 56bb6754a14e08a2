# One command sets up and runs the main job, one sets up and runs the tests:
#   make demo     # venv + install + `python -m coopuq.run` at the default (demo) scale
#   make test     # venv + install + the test suite
# TORCH picks the PyTorch build installed before the project (a CPU build by default).
PYTHON ?= python3
VENV   ?= .venv
TORCH  ?= torch==2.13.0
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.coopuq-installed

.PHONY: setup demo test test-all lint bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH)"
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: setup
	$(PY) -m coopuq.run

test: setup
	$(PY) -m pytest -q

test-all: setup
	$(PY) -m pytest -q -m "slow or not slow"

lint: setup
	$(VENV)/bin/ruff check coopuq tests benchmarks
	$(VENV)/bin/ruff format --check coopuq tests benchmarks

bench: setup
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_lidar.py

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache dist build
