# swarm-agent: `make demo` flies the ca4 crossing in the built-in simulator,
# `make test` runs lint, type checks and the test suite. Both install what they need.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test lint demo bench fuzz clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev,cluster]'
	touch $(STAMP)

lint: install
	$(VENV)/bin/ruff check swarm_agent tests bench tools
	$(VENV)/bin/ruff format --check swarm_agent tests bench tools
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports --no-cache

test: lint
	$(VENV)/bin/pytest -q

demo: install
	$(VENV)/bin/swarm-agent demo

bench: install
	$(PY) bench/run.py

clean:
	rm -rf $(VENV) out .mypy_cache .ruff_cache .pytest_cache
