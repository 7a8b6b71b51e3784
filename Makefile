# Two commands do all set-up: `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-all test-slow lint typecheck docs smoke smoke-extras bench clean venv ros-deps peer-karto warm

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/hybridnav demo

lint: $(STAMP)
	$(BIN)/ruff check src tests bench docs/hooks.py
	$(BIN)/ruff format --check src tests bench docs/hooks.py

typecheck: $(STAMP)
	$(BIN)/mypy

# the docs site (site/index.html); a broken link or anchor is an error
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# the checks before the suite run two at a time: the kernels' cache is compiled (warm) beside lint, the type check,
# the docs and the smoke install, so the suite does not compile them on its one core
test: $(STAMP)
	$(MAKE) --no-print-directory -j2 --output-sync=target lint typecheck docs smoke warm
	$(BIN)/python -m pytest

warm: $(STAMP)
	$(BIN)/python tests/warm_kernels.py

# what `make test` leaves out: the long tests, the fuzz tests' longer profile, each README install line
test-slow: $(STAMP) smoke-extras
	HYPOTHESIS_PROFILE=all $(BIN)/python -m pytest -m 'slow or fuzz'

test-all: test test-slow

# a base install (no extras) from a wheel of this checkout, in an environment of its own, checked as a new user
# meets it: tests/smoke_install.py (every command's help, the jobs that need no extra, each missing extra one line)
SMOKE := build/smoke
smoke: $(STAMP)
	rm -rf $(SMOKE) build/lib build/bdist.*
	$(BIN)/python -m pip wheel -q --no-deps -w $(SMOKE)/dist .
	$(PYTHON) -m venv $(SMOKE)/venv
	$(SMOKE)/venv/bin/python -m pip install -q $(SMOKE)/dist/*.whl
	$(SMOKE)/venv/bin/python tests/smoke_install.py --work $(SMOKE)/work
	rm -rf $(SMOKE)

# each install line of the README, as written, into an environment of its own, and the jobs of its extras
INSTALL_LINES := learn,detect learn detect ros2 slam viz ray bench sb3 docs
smoke-extras: $(STAMP)
	@for x in $(INSTALL_LINES); do \
		echo "== pip install '.[$$x]'"; rm -rf build/smoke-$$x build/lib build/bdist.*; \
		$(PYTHON) -m venv build/smoke-$$x && build/smoke-$$x/bin/python -m pip install -q ".[$$x]" \
		&& build/smoke-$$x/bin/python tests/smoke_install.py --extras $$x --work build/smoke-$$x/work \
		|| exit 1; rm -rf build/smoke-$$x; \
	done

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[dev,bench]'
	$(BIN)/hybridnav bench sim --json
	$(BIN)/hybridnav bench astar --json
	$(BIN)/hybridnav bench dwa --json
	$(BIN)/hybridnav bench detect --json
	$(BIN)/hybridnav bench localization --json
	$(BIN)/hybridnav bench train --json

# the SLAM peer for `hybridnav bench slam --peer karto`: yag-slam (OpenKarto's matcher + SPA, GPL-3.0) in an
# environment of its own, run in its own process by bench/peer_karto.py; hybridnav never imports it
KARTO_VENV ?= .venv-karto
peer-karto:
	test -x $(KARTO_VENV)/bin/python || $(PYTHON) -m venv $(KARTO_VENV)
	$(KARTO_VENV)/bin/python -m pip install -q yag-slam==0.3.0 opencv-python-headless

# ROS 1 (Noetic-era, Debian bookworm packages) for `hybridnav ros ...` and its tests; needs root or sudo
ROS_DEBS := ros-core python3-rospy python3-rosbag python3-sensor-msgs python3-nav-msgs python3-geometry-msgs \
	python3-std-msgs python3-tf2-msgs python3-rosgraph-msgs python3-actionlib python3-move-base-msgs \
	libfastrtps-dev fastddsgen g++
# (the last three: Fast DDS, ROS 2's default middleware, for the ROS 2 interop test's independent peer)
ros-deps:
	@if dpkg -s $(ROS_DEBS) >/dev/null 2>&1; then \
		echo "ROS 1 present"; \
	else \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $(ROS_DEBS); \
	fi

clean:
	rm -rf $(VENV) $(KARTO_VENV) build site *.egg-info src/*.egg-info
