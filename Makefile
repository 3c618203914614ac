# csom_mapper: `make demo` runs the paper world, `make test` the tests, `make bench` the benchmarks.
# Every target creates .venv itself when it is missing.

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
ifeq ($(ROS_DISTRO),jazzy)
VENV_FLAGS := --system-site-packages
EXTRAS := plot,eval,view,test
else
VENV_FLAGS :=
EXTRAS := ros,plot,eval,view,test
endif

# The browser tests (test/test_view_browser.py) drive Debian's chromium through playwright
# (playwright's own browser download cannot reach the network here). As root, `make test`
# installs it when it is missing; otherwise those tests skip and say how to enable them.
CHROMIUM := /usr/bin/chromium

.PHONY: venv test lint typecheck demo bench clean browser

venv: $(STAMP)

$(STAMP): setup.py csom_mapper/core/_speedups.c
	@test -x $(PY) || $(PYTHON) -m venv $(VENV_FLAGS) $(VENV)
	$(PY) -m pip install --quiet --upgrade pip setuptools wheel
	$(PY) -m pip install --quiet -e '.[$(EXTRAS)]'
	@touch $(STAMP)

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
	$(VENV)/bin/pytest -q test

demo: $(STAMP)
	$(VENV)/bin/csom demo --out runs/demo

bench: $(STAMP)
	$(VENV)/bin/csom bench core --json
	$(VENV)/bin/csom bench sim --json
	$(VENV)/bin/csom bench replay --json
	$(VENV)/bin/csom bench live --json
	$(VENV)/bin/csom bench soak --minutes 1 --rate 5000 --json

clean:
	rm -rf $(VENV) build install log .pytest_cache .ruff_cache .mypy_cache
