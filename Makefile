# The two quickstart commands: `make run` (main job) and `make test` (tests).
# Both create .venv inside the repo and install what they need on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip

.PHONY: run test docs bench clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip

# the reproduction pipeline: CPU torch first (these machines keep torch 2.13.0 on disk)
$(VENV)/.core: pyproject.toml | $(VENV)/bin/python
	$(PIP) install --quiet torch==2.13.0
	$(PIP) install --quiet -e ".[reproduce]"
	touch $@

# CPU torch first (these machines keep torch 2.13.0 on disk), then the dev extras
$(VENV)/.dev: pyproject.toml | $(VENV)/bin/python
	$(PIP) install --quiet torch==2.13.0
	$(PIP) install --quiet -e ".[dev]"
	touch $(VENV)/.core $@

# the main job: the paper's whole pipeline on the quick config (data, DAG, CATE, prior, the four
# methods on both learners, the sweep, statistics, figures, report); rerunning resumes
run: $(VENV)/.core
	$(PY) -m crl_sb3 reproduce --config quick --out results/quick

# the quality gates, in order, each failing the run: ruff, mypy, the tests with coverage
# (at least 85% of lines), the documentation site (warnings are errors), the wheel install check
test: $(VENV)/.dev
	$(PY) -m ruff check crl_sb3 tests benchmarks experiments examples
	$(PY) -m ruff format --check crl_sb3 tests benchmarks experiments examples
	$(PY) -m mypy
	$(PY) -m pytest -n 2 -m "slow or not slow" --cov --cov-report=term
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir $$(mktemp -d)
	bash .ci/wheel_check.sh $(PY)

docs: $(VENV)/.dev
	$(VENV)/bin/mkdocs serve

bench: $(VENV)/.dev
	$(PY) benchmarks/env_step_speed.py
	$(PY) benchmarks/causal_pipeline.py
	$(PY) benchmarks/agents_speed.py
	$(PY) benchmarks/engine_speed.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache build dist *.egg-info
