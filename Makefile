# Two entry points, each doing all set-up on a fresh machine (see README).
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
# MAVSDK-Python's published examples need the gRPC mavsdk<4 (tests/test_mavsdk_examples.py); the other MAVSDK
# tests use the native mavsdk 4.x of the test extras: 3.x goes beside it, on the examples' PYTHONPATH only
MAVSDK_EXAMPLES := 3.15.3

.PHONY: fly test bench clean sysdeps images

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

MAVSDK3 := $(VENV)/mavsdk3/.installed-$(MAVSDK_EXAMPLES)
$(MAVSDK3): $(STAMP)
	rm -rf $(VENV)/mavsdk3
	$(BIN)/pip install --quiet --target $(VENV)/mavsdk3 'mavsdk==$(MAVSDK_EXAMPLES)'
	touch $(MAVSDK3)

# MAVProxy for tests/test_signing.py (its `signing` module) and tests/test_px4_interface.py (integer parameters,
# modes), without its GUI dependencies (wxPython, OpenCV, VTK)
MAVPROXY_VERSION := 1.8.75
MAVPROXY := $(VENV)/mavproxy/.installed-$(MAVPROXY_VERSION)
$(MAVPROXY): $(STAMP)
	rm -rf $(VENV)/mavproxy
	$(BIN)/pip install --quiet --no-deps --target $(VENV)/mavproxy 'mavproxy==$(MAVPROXY_VERSION)' pyserial \
	  defusedxml pynmeagps
	touch $(MAVPROXY)

fly: $(STAMP)  ## the main job: the paper's 60 s flight, in-process, with its metrics table and plots
	$(BIN)/sitl fly paper --inprocess --out runs/paper

# Debian's packages the tests need: docker-compose (the compose tests, with the machine's Docker engine) and
# debootstrap (the offline base image of `make images`).
SYSDEPS := docker-compose debootstrap
sysdeps:
	@PATH="$$PATH:/usr/sbin:/sbin"; missing=""; \
	for p in $(SYSDEPS); do command -v $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else echo "note: not installed:$$missing (apt-get install$$missing); the Docker tests need them"; fi; fi

images: $(STAMP) sysdeps  ## the Docker images without a registry: Debian base + wheels from the host (docs/docker.md)
	PIP="$(BIN)/python -m pip" sh docker/build-images.sh

# two pytest-xdist workers, one test file each at a time, each in its own network namespace (tests/conftest.py);
# that needs root: elsewhere the suite runs serially (its tests share fixed ports)
TEST_WORKERS ?= $(shell [ "$$(id -u)" = 0 ] && echo 2 || echo 0)
test: $(STAMP) $(MAVSDK3) $(MAVPROXY) sysdeps  ## the test suite
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

AGAINST ?= HEAD~1
bench: $(STAMP)  ## benchmarks that print figures (not part of the test suite), then this tree against AGAINST
	$(BIN)/python -m benchmarks.run
	@if git rev-parse -q --verify '$(AGAINST)^{commit}' >/dev/null 2>&1; then \
	  $(BIN)/python -m benchmarks.against '$(AGAINST)'; \
	else echo "note: no commit $(AGAINST) here (a shallow clone?): no side-by-side run; make bench AGAINST=<rev>"; fi

clean:
	rm -rf $(VENV) runs .pytest_cache
