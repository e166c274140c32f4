# Two commands do everything: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# test processes at most (pytest-xdist; fewer on a machine with fewer cores)
TEST_PROCESSES ?= 2

.PHONY: run test benchmark clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(PY) scripts/run_system.py $(ARGS)

test: $(STAMP)
	$(PY) -m pytest --numprocesses=auto --maxprocesses=$(TEST_PROCESSES) $(PYTEST_ARGS)

benchmark: $(STAMP)
	$(PY) scripts/benchmark_tracking.py --seeds 50 --steps 900 --json runs/benchmark_tracking.json

clean:
	rm -rf $(VENV) runs .pytest_cache
