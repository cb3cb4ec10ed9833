# Two commands do everything on a fresh machine with Python 3.11+ and make:
#   make demo   - the demo network on the built-in point-stabilisation scenario
#   make test   - the whole test suite
#   make demo-hosts - the demo on five separate network stacks (Linux namespaces, as root)
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo demo-hosts test bench wheel-check clean

EXAMPLE_NODE := examples/battery_monitor

$(STAMP): pyproject.toml $(EXAMPLE_NODE)/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	# a node package of a user's, installed as a user would: its entry point registers its node type
	$(BIN)/python -m pip install --quiet --no-deps -e $(EXAMPLE_NODE)
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/axebot up --scenario point --speed max --duration 20

# every role in a network namespace of its own, the nodes joining the hub over TLS;
# the namespaces are made for the run and deleted after it (docs/deploy.md)
demo-hosts: $(STAMP)
	$(BIN)/python -m tests.netns --scenario point --duration 20

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The wheel is the product: built, installed into a fresh venv, and run from outside the
# source tree, so only what the wheel ships (code, scenarios, DBC) is there.
WHEEL_DIR := build/wheel-check
wheel-check: $(STAMP)
	rm -rf $(WHEEL_DIR) && mkdir -p $(WHEEL_DIR)
	$(BIN)/python -m pip wheel --quiet --no-deps --wheel-dir $(WHEEL_DIR)/dist .
	$(PYTHON) -m venv $(WHEEL_DIR)/venv
	$(WHEEL_DIR)/venv/bin/python -m pip install --quiet $(WHEEL_DIR)/dist/*.whl
	cd $(WHEEL_DIR) && venv/bin/axebot up --scenario point --duration 5 --speed max
	cd $(WHEEL_DIR) && venv/bin/axebot schedule table2 --duration 1
	cd $(WHEEL_DIR) && venv/bin/python -c "import axebot; print('wheel ok:', axebot.__file__)"

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) runs build *.egg-info .pytest_cache
