# Two entry points for a fresh machine with Python >= 3.11:
#   make run   - set up .venv and reproduce the paper's experiment into results/
#   make test  - set up .venv (with the test extras) and run ruff and the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= results
# The suite (but the real-time tests) in parallel processes, one per CPU, at most 8:
# most of its time is numba compiling kernels, one core each. `make test
# PYTEST_WORKERS=` runs it in one process.
PYTEST_WORKERS ?= -n logical --maxprocesses 8 --dist loadfile

.PHONY: run test lint bench clean

$(BIN)/.installed: pyproject.toml examples/sliding_mode_law/pyproject.toml examples/adaptive_friction_law/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,mujoco,dask,ray,animate,cluster,tune]"
	$(BIN)/python -m pip install --quiet -e examples/sliding_mode_law -e examples/adaptive_friction_law
	# compile the paper's kernels into the cache now, not in the first result (docs/performance.md)
	$(BIN)/python -m rapm._warm
	touch $@

run: $(BIN)/.installed
	$(BIN)/rapm reproduce --scenario ideal --fair --out $(OUT)/ideal
	$(BIN)/rapm reproduce --scenario realistic --fair --seeds 20 --out $(OUT)/realistic

test: $(BIN)/.installed
	$(BIN)/ruff check src tests examples
	$(BIN)/ruff format --check src tests examples
	$(BIN)/python -m pytest -q -m "not realtime" $(PYTEST_WORKERS)
	$(BIN)/python -m pytest -q -m realtime

bench: $(BIN)/.installed
	$(BIN)/rapm bench

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache
