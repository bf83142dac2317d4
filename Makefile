# subcontact: two commands on a fresh machine: `make run` and `make test`.
#   make run        the core install (what running a scenario needs) and the paper set-point scenario
#   make test       the whole suite, lint and type checks (CI's command, .ci/run): the [dev] install
#   make test-fast  the suite without the tests marked slow (pytest -m "not slow"), for the edit loop
#   make lint       ruff and mypy over fmu_src (configured in pyproject.toml)
# Both test targets run pytest in PYTEST_WORKERS processes (pytest-xdist; 0: in this one process).
PYTHON ?= python3
PYTEST_WORKERS ?= 2
PYTEST := -m pytest -q -n $(PYTEST_WORKERS) --dist loadscope
VENV   := .venv
PY     := $(VENV)/bin/python
CORE   := $(VENV)/.installed-core
DEV    := $(VENV)/.installed

.PHONY: venv run test test-fast test-setup lint build bench clean

# the development install (every extra): what the tests, lint and benchmarks need
venv: $(DEV)

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip setuptools wheel

$(CORE): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install -e .
	touch $(CORE)

$(DEV): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install -e '.[dev]'
	touch $(CORE) $(DEV)

build: $(CORE)
	$(PY) -m subcontact build --out build/fmus

# `subcontact run` builds build/fmus only when an FMU is missing or was built from other sources
run: $(CORE)
	$(PY) -m subcontact run scenarios/paper_setpoint.toml --out results/paper_setpoint

# what the standalone FMUs' cross-platform tests run on: wine64 (win64 binaries), mingw-w64 (the win64 build of
# tests/native/host.c), qemu-user-static and libc6-arm64-cross (aarch64-linux binaries); the tests skip with a
# reason without them.
# Installs with apt-get as root; does nothing elsewhere.
TEST_PACKAGES := wine64 gcc-mingw-w64-x86-64 qemu-user-static libc6-arm64-cross chromium
test-setup:
	@if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  missing=$$(for p in $(TEST_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	  if [ -n "$$missing" ]; then (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	    --no-install-recommends $$missing) || echo "test-setup: apt-get could not install $$missing (the tests that need them skip)"; fi; \
	else echo "test-setup: no apt-get or not root: $(TEST_PACKAGES) not installed (the tests that need them skip)"; fi


lint: $(DEV)
	$(PY) -m ruff check fmu_src
	$(PY) -m mypy fmu_src/subcontact

# a failing lint or test fails the target (make stops at the first failing command, with a non-zero status)
# --durations: CI's log lists the 25 slowest tests (where the suite's time goes)
test: test-setup lint
	$(PY) $(PYTEST) --durations=25

test-fast: $(DEV)
	$(PY) $(PYTEST) -m "not slow"

bench: $(DEV)
	$(PY) benchmarks/run.py

clean:
	rm -rf build results .pytest_cache .mypy_cache .ruff_cache
