# The only set-up a user needs: `make demo` and `make test` (each creates .venv first).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test bench lint schema mutate clean

$(VENV)/.base: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e .
	touch $@

$(VENV)/.fast: $(VENV)/.base pyproject.toml
	$(PY) -m pip install --quiet -e '.[fast]'
	touch $@

$(VENV)/.test: $(VENV)/.base pyproject.toml
	$(PY) -m pip install --quiet -e '.[test,mujoco,dask,pandas,progress,fast]'
	touch $@

demo: $(VENV)/.fast
	$(VENV)/bin/blf-pin run scenarios/paper_case2.yaml

# The suite on 2 pytest-xdist workers; the tests that time the wall clock or a signal's
# latency (marked `serial`) run one after another on one of them (tests/conftest.py).
TEST_WORKERS ?= 2
test: $(VENV)/.test
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

# the JSON Schema and README's key table, from blf_pin/scenario_format.py (a test checks them)
schema: $(VENV)/.base
	$(PY) -m blf_pin.schema

# Mutation testing (not part of `make test`): mutmut over these modules of blf_pin (those
# that do not exist yet are skipped), each mutant against the fast test selection of
# pyproject.toml's [tool.mutmut]; niced, one mutant at a time by default (shared machine).
MUTATE_MODULES ?= barrier controller observer simulate component plant
MUTATE_JOBS ?= 1
$(VENV)/.mutation: $(VENV)/.test pyproject.toml
	$(PY) -m pip install --quiet -e '.[mutation]'
	touch $@

mutate: $(VENV)/.mutation
	nice -n 19 $(PY) tools/mutate.py --jobs $(MUTATE_JOBS) $(MUTATE_MODULES)

bench: $(VENV)/.fast
	$(PY) benchmarks/bench_steps.py

lint: $(VENV)/.test
	$(PY) -m pip install --quiet -e '.[dev]'
	$(PY) -m ruff check blf_pin tests benchmarks
	$(PY) -m mypy blf_pin

clean:
	rm -rf $(VENV) runs build *.egg-info .pytest_cache mutants
