# subcontact: two commands on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv run test build bench clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip setuptools wheel
	$(PY) -m pip install -e '.[dev]'
	touch $(STAMP)

build: venv
	$(PY) -m subcontact build --out build/fmus

# `subcontact run` builds build/fmus only when an FMU is missing or was built from other sources
run: venv
	$(PY) -m subcontact run scenarios/paper_setpoint.toml --out results/paper_setpoint

test: venv
	$(PY) -m pytest -q

bench: venv
	$(PY) benchmarks/run.py

clean:
	rm -rf build results .pytest_cache
