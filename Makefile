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

.PHONY: setup demo episode test test-all lint bench-quick bench bench-calibration clean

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

# Each benchmark prints its own numbers, then the wall time it took (measured on the 2-core
# machine under load: bench-quick about 1 min; README: Quickstart).
timed = @start=$$(date +%s); $(PY) benchmarks/$(1) || exit $$?; \
	echo "bench    benchmarks/$(1): $$(( $$(date +%s) - start )) s"

bench-quick: setup  # the kernels: simulator, LiDAR, grids, data loading
	$(call timed,bench_env.py)
	$(call timed,bench_lidar.py)
	$(call timed,bench_ogm.py)
	$(call timed,bench_data.py)

bench: bench-quick  # + the networks, the observations, the RL loop and the evaluation
	$(call timed,bench_predictor.py)
	$(call timed,bench_policy_net.py)
	$(call timed,bench_rl_observations.py)
	$(call timed,bench_rl.py --threads 1)
	$(call timed,bench_rl.py --threads 1 --method coopuq --decoder direct)
	$(call timed,bench_navigate.py)

bench-calibration: setup  # the NavMesh row and stand-still hit rate per scenario (~25 min)
	$(PY) benchmarks/bench_calibration.py --factors --factor-episodes 100

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache dist build
