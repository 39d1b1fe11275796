# Riderless-bicycle control stack. `make run` rides the short track; `make test` runs lint and
# every test. Both run `make setup` first, which is idempotent and fast when nothing changed.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
PYTHON ?= python3
ROOT := $(CURDIR)
VENV := $(ROOT)/.venv
ROS_NATIVE := $(wildcard /opt/ros/jazzy/setup.bash)
ENV := source $(ROOT)/scripts/env.sh
# colcon runs under the venv's interpreter, so the entry points' shebang is one that sees every
# Python dependency (scripts/venv_colcon.py)
COLCON := cd $(ROOT)/ros2_ws && COLCON_DEFAULTS_FILE=$(ROOT)/ros2_ws/colcon_defaults.yaml python $(ROOT)/scripts/venv_colcon.py
PYTEST_ARGS ?=
RUN_ARGS ?= --track short --speed-kmh 14

ifeq ($(ROS_NATIVE),)
REQS := requirements/ros-wheels.txt requirements/python.txt requirements/dev.txt
VENV_FLAGS :=
else
REQS := requirements/python.txt requirements/dev.txt
VENV_FLAGS := --system-site-packages
endif
# Standard interface packages the wheels lack (ros2_ws/wheel_compat/README.md): built only where
# /opt/ros/jazzy does not provide them.
ifeq ($(wildcard /opt/ros/jazzy/share/tf2_msgs/package.xml),)
COLCON_PATHS := --base-paths ../src ../hardware ../bringup wheel_compat
else
COLCON_PATHS :=
endif

.PHONY: setup build test test-ride lint run bench clean help
.DEFAULT_GOAL := help

help:
	@echo "make setup   create .venv (ROS 2 Jazzy wheels unless /opt/ros/jazzy exists) and build"
	@echo "make run     ride the short track at 14 km/h with every node in its own process"
	@echo "make test    ruff + the whole pytest suite"
	@echo "make lint    ruff only"
	@echo "make test-ride  only the real-time graph rides, also without SCHED_FIFO (docs/graph.md)"
	@echo "make bench   the benchmarks (JSON on stdout)"

# The venv is rebuilt only when a requirements file changes.
$(VENV)/.stamp-reqs: $(REQS) requirements/constraints.txt
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV_FLAGS) $(VENV)
	$(VENV)/bin/python -m pip install -q --disable-pip-version-check --upgrade pip
	$(VENV)/bin/python -m pip install -q --disable-pip-version-check \
	  -c requirements/constraints.txt $(foreach r,$(REQS),-r $(r))
ifeq ($(ROS_NATIVE),)
	$(VENV)/bin/python scripts/fix_ros_wheels.py
endif
	touch $@

setup: $(VENV)/.stamp-reqs
	@$(MAKE) --no-print-directory build

# colcon, then the Whipple bicycle's generated and compiled code (cached; bike_model.whipple_codegen)
build:
	$(ENV) && flock $(ROOT)/ros2_ws/.colcon.lock -c "$(COLCON) build $(COLCON_PATHS)"
	$(ENV) && python -m bike_model.whipple_codegen

lint: setup
	$(ENV) && ruff check .

# the tests that spawn no process on both cores (pytest-xdist), then those that start nodes
# but assert no wall-clock timing (lockstep rides, parameter and launch checks) on both
# cores, then the real-time rides and the nodes' rate and timing tests (markers ride,
# realtime: they need the cores to themselves) one at a time (docs/decisions.md)
test: setup
	$(ENV) && ruff check . && python -m pytest -m "not ros and not realtime" -n 2 $(PYTEST_ARGS) \
	  && python -m pytest -m "ros and not ride and not realtime" -n 2 $(PYTEST_ARGS) \
	  && python -m pytest -m "ride or realtime" $(PYTEST_ARGS)

# Only the real-time rides of the whole graph (integration, replay, interop, CAN end to end),
# also where SCHED_FIFO is refused (`make test` skips them there: docs/graph.md).
test-ride: setup
	$(ENV) && BIKE_RIDE_TESTS=always python -m pytest -m ride $(PYTEST_ARGS)

run: setup
	$(ENV) && bike run $(RUN_ARGS)

bench: setup
	$(ENV) && for b in bench/bench_*.py; do echo "== $$b"; python $$b --json; done

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
