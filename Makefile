# subcontact: two commands on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv run test test-setup build bench clean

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

# what the standalone FMUs' cross-platform tests run on: wine64 (win64 binaries), mingw-w64 (the win64 build of
# tests/native/host.c), qemu-user-static and libc6-arm64-cross (aarch64-linux binaries); the tests skip with a
# reason without them.
# Installs with apt-get as root; does nothing elsewhere.
TEST_PACKAGES := wine64 gcc-mingw-w64-x86-64 qemu-user-static libc6-arm64-cross
test-setup:
	@if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  missing=$$(for p in $(TEST_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	  if [ -n "$$missing" ]; then (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	    --no-install-recommends $$missing) || echo "test-setup: apt-get could not install $$missing (the tests that need them skip)"; fi; \
	else echo "test-setup: no apt-get or not root: $(TEST_PACKAGES) not installed (the tests that need them skip)"; fi

test: venv test-setup
	$(PY) -m pytest -q

bench: venv
	$(PY) benchmarks/run.py

clean:
	rm -rf build results .pytest_cache
