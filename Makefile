# uavfire — the two commands a user types are `make train SCENARIO=5` and `make test`.
# Both set themselves up (as does `make docs`): `.venv` is made by `make setup` on first use.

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

.PHONY: setup lock test docs lint format train bench clean

# CONSTRAINTS: the exact versions the kept results were made with (`make lock` rewrites it
# from .venv); `make setup CONSTRAINTS=` installs the newest versions pyproject.toml allows.
CONSTRAINTS ?= constraints.txt

# torch first and pinned: 2.13.0 is a CPU build on this machine's disk; an unpinned
# torch (pulled in by stable-baselines3) would fetch a multi-GB CUDA build.
$(BIN)/.installed: pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet $(if $(CONSTRAINTS),-c $(CONSTRAINTS)) -e '.[test,ray,docs]'
	touch $@

setup: $(BIN)/.installed

# The local-version tag (torch's "+cpu") is dropped: `torch==2.13.0` matches the CPU build.
lock:
	@test -x $(BIN)/pip || { echo 'make lock: no $(VENV) to read versions from; run make setup CONSTRAINTS= first' >&2; exit 1; }
	{ echo '# Exact versions of every package in .venv; written by `make lock`, read by `make setup`.'; \
	  $(BIN)/pip freeze --all --exclude-editable | grep -v '^pip==' | sed 's/+[A-Za-z0-9.]*$$//'; } > $(CONSTRAINTS).tmp
	mv $(CONSTRAINTS).tmp $(CONSTRAINTS)

# The suite runs on one pytest-xdist worker per core, a test file to a worker (a file's
# module fixtures are built once, and the Ray tests of test_sweep.py never run side by side).
# The files are handed out longest first (tests/conftest.py, SLOWEST_FILES) so that no worker
# starts a long file while the other runs out of work; the slowest tests are listed at the end.
PYTEST_WORKERS ?= auto

test: setup
	$(BIN)/ruff check uavfire tests
	MUJOCO_GL=egl $(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadfile --no-loadscope-reorder --durations=15

# The documentation site (Sphinx + MyST + furo), warnings as errors.  autosummary writes the
# API pages into docs/generated/ on every build; they are removed first so that a module
# that has gone leaves no stale page behind.
docs: setup
	rm -rf docs/generated
	MUJOCO_GL=egl $(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html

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
	rm -rf $(VENV) .pytest_cache .ruff_cache docs/_build docs/generated
