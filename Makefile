# The two commands of the README's quick start, and a few more. Each sets up what it needs.
VENV := .venv
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# Our matrices are small: threaded BLAS only adds stalls on a shared 2-core machine.
export OPENBLAS_NUM_THREADS ?= 1
PYTHON := $(VENV)/bin/python

.PHONY: setup demo test lint bench workspace clean

setup:
	@bash scripts/setup.sh

demo: setup
	$(VENV)/bin/ar601m-grasp demo

# The project's tests, then the example of a downstream package's test (its own pytest root).
test: setup
	$(PYTHON) -m pytest -q test
	$(PYTHON) -m pytest -q examples/downstream_test

lint: setup
	$(PYTHON) -m ruff check ar601m_grasp test bench examples
	$(PYTHON) -m mypy ar601m_grasp

bench: setup
	$(PYTHON) bench/ik.py

workspace: setup
	$(VENV)/bin/ar601m-grasp workspace

clean:
	rm -rf build install log out
