# Everything a user or CI needs: `make demo` (set up .venv, run the main job),
# `make test` (set up .venv, run the tests). Nothing is installed outside .venv.
VENV ?= .venv
PY := $(VENV)/bin/python
PYTHON ?= python3

# DDS stays on loopback, in our own domain (see README, "Running ROS here").
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp

.PHONY: setup demo test bench clean

$(VENV)/.installed: requirements.txt setup.py setup.cfg package.xml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $@

setup: $(VENV)/.installed

# The main job: the whole node graph (world, expert planner, demonstrator, learner,
# planner on the learned cost) as separate processes; ends with results/graph/graph.png.
demo: setup
	$(VENV)/bin/deep-learch-graph --out results/graph

test: setup
	$(PY) -m pytest -q test

bench: setup
	$(PY) bench/planner.py

clean:
	rm -rf $(VENV) build install log results *.egg-info
