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

run: venv
	$(PY) -m subcontact build --out build/fmus
	$(PY) -m subcontact run scenarios/paper_setpoint.toml --out results/paper_setpoint

# One pytest process per test file: pythonfmu 0.7.0 leaves process-wide state behind after an FMU
# reports Fatal (the error-path tests do that on purpose), which would leak into later files.
test: venv
	@fail=0; for f in tests/test_*.py; do \
	  echo "== $$f"; $(PY) -m pytest -q -p no:cacheprovider $$f || fail=1; \
	done; test $$fail = 0 && echo "all test files passed"

bench: venv
	$(PY) benchmarks/run.py

clean:
	rm -rf build results .pytest_cache
