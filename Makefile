# Two commands do everything: `make run` and `make test` (and `make lint`, which CI runs first).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# test processes (pytest-xdist): the ROS tests mostly wait on other processes, so 3 keep 2 cores busy
TEST_PROCESSES ?= 3

.PHONY: run test test-workspace lint benchmark clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,lint]'
	touch $(STAMP)

run: $(STAMP)
	$(PY) scripts/run_system.py $(ARGS)

test: $(STAMP)
	$(PY) -m pytest --numprocesses=$(TEST_PROCESSES) -m "not workspace" $(PYTEST_ARGS)

# the repository as a ROS 2 workspace: colcon list, build (plain and --symlink-install), test, the install space
test-workspace: $(STAMP)
	$(PY) -m pytest -m workspace tests/tools/test_workspace.py $(PYTEST_ARGS)

# ruff (pyflakes, bugbear, import order), the layer contracts (import-linter), no function over 80 lines,
# no import cycle inside a room
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests scripts docs/examples
	$(VENV)/bin/lint-imports --no-cache
	$(PY) scripts/check_function_length.py src
	$(PY) scripts/check_import_cycles.py

benchmark: $(STAMP)
	$(PY) scripts/benchmark_tracking.py --seeds 50 --steps 900 --json runs/benchmark_tracking.json

clean:
	rm -rf $(VENV) runs .pytest_cache
