# csom_mapper: `make demo` runs the paper world, `make test` the tests, `make check` the quick
# checks (no DDS), `make bench` the benchmarks. Every target creates .venv itself when it is missing.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

# DDS stays on this machine, whatever the caller's environment says.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export PYTHONUNBUFFERED := 1

# In a sourced ROS 2 Jazzy install, use its rclpy and messages instead of the PyPI wheels.
# constraints.txt pins every package to the versions the tests passed with. A sourced Jazzy
# install brings its own numpy and ROS packages (its compiled modules are built against them),
# so there the pins of those are left out and the system's are used.
ifeq ($(ROS_DISTRO),jazzy)
VENV_FLAGS := --system-site-packages
EXTRAS := sim,plot,eval,cluster,view,test
PINS := $(VENV)/constraints-jazzy.txt
else
VENV_FLAGS :=
EXTRAS := ros,interfaces,sim,plot,eval,cluster,view,test
PINS := constraints.txt
endif

# The browser tests (test/test_view_browser.py) drive Debian's chromium through playwright
# (playwright's own browser download cannot reach the network here). As root, `make test`
# installs it when it is missing; otherwise those tests skip and say how to enable them.
CHROMIUM := /usr/bin/chromium

# The tests that need no DDS, no subprocess of ours and no browser, and are quick: `make check`.
QUICK := not ros and not browser and not slow
# `make test` runs the tests without DDS or a browser in TEST_JOBS processes (pytest-xdist, a
# test file's tests in one process, so its module fixtures run once), then the DDS and browser
# tests the same way: each process reserves a ROS_DOMAIN_ID of its own (test/conftest.py), so
# the two never hear each other's nodes; their files, ports (the view's port 0) and locks are
# their own; and their waits allow for a busy machine, which a second process is. Last, alone,
# the test marked `alone` (test/test_shutdown.py): it loads every core on purpose.
# DDS_JOBS=1 runs the DDS and browser tests one at a time.
TEST_JOBS ?= 2
DDS_JOBS ?= $(TEST_JOBS)

.PHONY: venv test check lint typecheck demo bench clean browser constraints

venv: $(STAMP)

# The typed interfaces (msg_defs/csom_msgs, and tf2_msgs where none is installed) are generated and built into the venv from the
# rosidl wheels (tools/build_interfaces.py); in a sourced ROS install colcon builds them.
INTERFACE_FILES := $(wildcard msg_defs/*_msgs/*.txt msg_defs/*_msgs/*.xml \
    msg_defs/*_msgs/msg/*.msg msg_defs/*_msgs/srv/*.srv) tools/build_interfaces.py \
    tools/rosidl_wheels.cmake

# The core's compiled modules are built from their .py and .pxd (setup.py: COMPILED_CORE), so
# an edit of either rebuilds them (a stale build would shadow the edited .py).
COMPILED_CORE := $(addprefix csom_mapper/core/,evidence_grid spatial_index node_store learning)

$(STAMP): setup.py constraints.txt pyproject.toml $(addsuffix .py,$(COMPILED_CORE)) \
    $(wildcard csom_mapper/core/*.pxd) csom_mapper/ros/_exit_watchdog.c \
    $(INTERFACE_FILES)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV_FLAGS) $(VENV)
	@if [ "$(PINS)" != constraints.txt ]; then \
	    grep -v -i -E '^(numpy|ros-|rclpy|rcl|rmw|rosidl|[a-z_]+_msgs|[a-z_]+_interfaces)' \
	        constraints.txt > $(PINS); fi
	$(PY) -m pip install --quiet -c $(PINS) --upgrade pip setuptools wheel
	$(PY) -m pip install --quiet -c $(PINS) -e '.[$(EXTRAS)]'
	$(PY) tools/build_interfaces.py
	@touch $(STAMP)

# Moves the pins forward: a fresh venv without them, its versions written to constraints.txt.
# Then run `make test` with PYTHON=python3.11 and PYTHON=python3.12 before committing the file.
constraints:
	rm -rf .venv-pins
	$(PYTHON) -m venv .venv-pins
	.venv-pins/bin/python -m pip install --quiet --upgrade pip setuptools wheel
	.venv-pins/bin/python -m pip install --quiet -e '.[ros,interfaces,sim,plot,eval,cluster,view,test]'
	{ sed -n '/^#/p' constraints.txt; \
	  .venv-pins/bin/python -m pip list --format=freeze 2>/dev/null | grep -i -E '^(pip|setuptools|wheel)=='; \
	  .venv-pins/bin/python -m pip freeze --exclude-editable 2>/dev/null | grep -v -E '^(-e|#)'; } > constraints.new
	mv constraints.new constraints.txt
	rm -rf .venv-pins

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# mypy.ini: strict on the core, the formats and the pose filter, checked elsewhere.
typecheck: $(STAMP)
	$(VENV)/bin/mypy

browser:
	@if [ ! -x $(CHROMIUM) ] && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo 'make: installing chromium for the browser tests (apt-get)'; \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null \
	    || { apt-get update -q >/dev/null \
	         && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null; } \
	    || echo 'make: chromium could not be installed; the browser tests will skip'; \
	fi

test: $(STAMP) lint typecheck browser
	$(VENV)/bin/pytest -q -n $(TEST_JOBS) --dist loadfile -m 'not ros and not browser' test
	$(VENV)/bin/pytest -q -n $(DDS_JOBS) --dist loadfile -m '(ros or browser) and not alone' test
	$(VENV)/bin/pytest -q -m alone test

# The quick loop while changing the code: ruff, mypy and the tests without DDS (about 2 minutes).
check: $(STAMP) lint typecheck
	$(VENV)/bin/pytest -q -m '$(QUICK)' test

demo: $(STAMP)
	$(VENV)/bin/csom demo --out runs/demo

bench: $(STAMP)
	$(VENV)/bin/csom bench core --json
	$(VENV)/bin/csom bench sim --json
	$(VENV)/bin/csom bench replay --json
	$(VENV)/bin/csom bench live --json
	$(VENV)/bin/csom bench soak --minutes 1 --rate 5000 --json
	$(VENV)/bin/csom bench view --json
	$(VENV)/bin/csom bench team --robots 20 --json

clean:
	rm -rf $(VENV) .venv-pins build install log .pytest_cache .ruff_cache .mypy_cache
