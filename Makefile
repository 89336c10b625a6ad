# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
# Without a ROS install the ROS 2 Jazzy wheels come from PyPI; with one sourced
# (ROS_DISTRO set) the venv sees the system rclpy instead.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-$(if $(ROS_DISTRO),system-ros,ros-wheels)

# DDS discovery stays on this machine: never start a node without it.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: all demo test test-fast bench clean browser

all: test

$(STAMP): setup.py package.xml requirements-ros.txt
	@test -x $(PY) || $(PYTHON) -m venv $(if $(ROS_DISTRO),--system-site-packages) $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@if [ -z "$$ROS_DISTRO" ]; then $(PY) -m pip install --quiet -r requirements-ros.txt; \
	else echo "ROS_DISTRO=$$ROS_DISTRO: using the system rclpy"; fi
	@# numba compiles the suite's kernels once here (the nodes' and the in-process loop's,
	@# about a minute), not in four processes at a first run
	$(PY) -m arm_loop.warmup
	@touch $@

# The paper's comparison over DDS in lockstep: tables on stdout, report and plots in runs/compare/
demo: $(STAMP)
	$(VENV)/bin/arm-motion compare --out runs/compare

test: $(STAMP) browser
	$(PY) -m pytest -q

# Every ROS-free test (model, planner, control, sim, metrics, architecture): under a minute
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

# The viewer's browser test (test/suite/test_view.py) needs Debian's chromium: installed here
# when missing and we are root; otherwise the test is skipped and says why.
browser:
	@command -v chromium >/dev/null || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	  else echo "chromium is not installed and this is not root: test/suite/test_view.py will be skipped (apt-get install chromium as root)"; fi; }

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	$(PY) bench/model.py

clean:
	rm -rf $(VENV) build install log *.egg-info .pytest_cache
