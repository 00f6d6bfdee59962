# energy_planner — every target sets up what it needs on first use and skips what is done.
#   make demo    the main job
#   make test    the test suite
#   make bench   the benchmarks (writes docs/BENCHMARKS.md)
SHELL := /bin/bash
.DEFAULT_GOAL := demo

PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
VENV_STAMP := $(VENV)/.installed-$(shell sha1sum requirements.lock | cut -c1-12)
BUILD_STAMP := install/.built
SOURCES := $(shell find energy_planner msg_defs config resource -type f -not -name '*.pyc') \
           package.xml setup.py setup.cfg
# Run a command inside the built workspace.
IN_WS := source scripts/workspace.sh &&

.PHONY: setup build demo test test-long bench clean

setup: $(VENV_STAMP)

$(VENV_STAMP): requirements.lock
	@echo "== setting up $(VENV) from requirements.lock"
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	rm -f $(VENV)/.installed-*
	touch $@

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(VENV_STAMP) $(SOURCES)
	@echo "== colcon build"
	source scripts/venv_ros.sh && colcon build --base-paths . msg_defs --event-handlers console_cohesion- summary+ \
	  --cmake-args -DPython3_EXECUTABLE=$(CURDIR)/$(VENV)/bin/python -DBUILD_TESTING=OFF
	touch $@

CELL ?= pick_and_place
# The lines of robots write their section of docs/DEMO_LINES.md; another cell only out/.
LINE_CELLS := line4 line12
demo: $(BUILD_STAMP)
	$(IN_WS) python -m energy_planner.cli demo --cell $(CELL) $(if $(filter pick_and_place,$(CELL)),--results docs/DEMO.md,--out out/$(CELL) $(if $(filter $(LINE_CELLS),$(CELL)),--results docs/DEMO_LINES.md --section))

test: $(BUILD_STAMP)
	$(IN_WS) python -m pytest -q test

test-long: $(BUILD_STAMP)
	$(IN_WS) ENERGY_PLANNER_LONG_TESTS=1 python -m pytest -q test

bench: $(BUILD_STAMP)
	$(IN_WS) python bench/run.py

clean:
	rm -rf build install log
