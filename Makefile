# One command sets up and runs the main job, one sets up and runs the tests:
#   make demo     # venv + install + the whole paper (Table I, Table II, Fig. 3-5) at the default (demo) scale
#   make test     # venv + install + the test suite
#   make episode  # venv + install + simulate and render test-scenario episodes
# TORCH is the PyTorch installed before the project, from TORCH_INDEX when set: PyPI's
# torch on Linux x86-64 is the CUDA build (several GB of NVIDIA libraries); for the CPU-only
# build: `make setup TORCH_INDEX=https://download.pytorch.org/whl/cpu` (README: PyTorch builds).
# ARGS adds Hydra overrides, e.g. `make demo ARGS=scale=smoke`.
PYTHON ?= python3
VENV   ?= .venv
TORCH  ?= torch==2.13.0
TORCH_INDEX ?=
ARGS   ?=
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.coopuq-installed

.PHONY: setup demo episode test test-all lint bench bench-calibration clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@echo "setting up $(VENV): creating the virtual environment and upgrading pip ..."
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	@echo "setting up $(VENV): installing PyTorch ($(TORCH)$(if $(TORCH_INDEX), from $(TORCH_INDEX)); another build: TORCH_INDEX=...) ..."
	$(PY) -m pip install --quiet "$(TORCH)" $(if $(TORCH_INDEX),--index-url "$(TORCH_INDEX)")
	@echo "setting up $(VENV): installing coopuq and its dependencies (editable, with the dev tools) ..."
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)
	@echo "setting up $(VENV): done (activate it with: source $(VENV)/bin/activate)"

demo: setup
	$(PY) -m coopuq.run -m fusion=early,late,none $(ARGS)

episode: setup
	$(PY) -m coopuq.run job=episodes $(ARGS)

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
	$(PY) benchmarks/bench_ogm.py
	$(PY) benchmarks/bench_data.py
	$(PY) benchmarks/bench_predictor.py
	$(PY) benchmarks/bench_policy_net.py
	$(PY) benchmarks/bench_rl_observations.py
	$(PY) benchmarks/bench_rl.py --threads 1
	$(PY) benchmarks/bench_rl.py --threads 1 --method coopuq --decoder direct
	$(PY) benchmarks/bench_navigate.py

bench-calibration: setup  # the NavMesh row and stand-still hit rate per scenario (~25 min)
	$(PY) benchmarks/bench_calibration.py --factors --factor-episodes 100

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache dist build
