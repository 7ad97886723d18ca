# uavfire — the two commands a user types are `make train SCENARIO=5` and `make test`.
# Both set themselves up: `.venv` is made by `make setup` on first use.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
SCENARIO ?= 5
EPISODES ?=
SEED ?=
OUT ?=
# ARGS: any further `uavfire train` flags, e.g. make train SCENARIO=2 ARGS="--max-steps 40 --no-video"
ARGS ?=
TRAIN_ARGS := --scenario $(SCENARIO) $(if $(EPISODES),--episodes $(EPISODES)) $(if $(SEED),--seed $(SEED)) $(if $(OUT),--out $(OUT)) $(ARGS)

.PHONY: setup test lint format train bench clean

# torch first and pinned: 2.13.0 is a CPU build on this machine's disk; an unpinned
# torch (pulled in by stable-baselines3) would fetch a multi-GB CUDA build.
$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test,ray]'
	touch $@

setup: $(BIN)/.installed

test: setup
	$(BIN)/ruff check uavfire tests
	MUJOCO_GL=egl $(BIN)/python -m pytest -q

lint: setup
	$(BIN)/ruff check uavfire tests

format: setup
	$(BIN)/ruff format uavfire tests
	$(BIN)/ruff check --fix uavfire tests

train: setup
	MUJOCO_GL=egl $(BIN)/uavfire train $(TRAIN_ARGS)

bench: setup
	MUJOCO_GL=egl $(BIN)/uavfire bench

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
