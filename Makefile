# The two commands of the README (each creates .venv and installs the project into it), and the
# tiers one by one (tests/tiers.py): unit (pure, seconds), sim (MuJoCo in-process), contract (one
# service on a loopback router), integration (whole stacks).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: test test-fast test-sim test-contract test-integration demo install clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,tools]'
	touch $(STAMP)

install: $(STAMP)

# every tier; the unit tier runs alone first, so its guard (no mujoco, no zenoh) binds; the others on
# TEST_JOBS pytest-xdist workers (tests/conftest.py: the long whole-stack files share one worker)
TEST_JOBS ?= 2
test: $(STAMP)
	$(PY) -m pytest -q tests/unit
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadgroup --no-loadscope-reorder tests/sim tests/contract tests/integration

test-fast: $(STAMP)
	$(PY) -m pytest -q tests/unit

test-sim: $(STAMP)
	$(PY) -m pytest -q tests/sim

test-contract: $(STAMP)
	$(PY) -m pytest -q tests/contract

test-integration: $(STAMP)
	$(PY) -m pytest -q tests/integration

demo: $(STAMP)
	$(VENV)/bin/elle demo

clean:
	rm -rf $(VENV) runs out .pytest_cache
