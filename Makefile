# The README's quick start: `make demo`, `make test` and `make docs`. Each first makes (or reuses)
# the project's own virtual environment, .venv, and installs the package and what the
# tests need into it from PyPI; the system interpreter is never touched (PEP 668).
PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test install system-deps lint bench docs

$(VPY):
	@$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); \
	  echo "clickswarm: '$(PYTHON) -m venv' failed; install venv first (Debian/Ubuntu: apt-get install python3-venv)" >&2; \
	  exit 1; }

$(STAMP): pyproject.toml | $(VPY)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q -e '.[test]'
	@touch $(STAMP)

install: $(STAMP)

# Debian packages the browser, WEKA and network-namespace tests use (run as root)
system-deps:
	apt-get update -q
	DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium weka iproute2 gcc

demo: $(STAMP)
	$(VPY) -m clickswarm demo --out report

# two test files at a time (pytest-xdist, a file's tests on one worker): most of the suite
# waits on games of separate processes, so a 2-core host gets through it in about half
# of the time
test: $(STAMP)
	$(VPY) -m pytest -q -n 2 --dist loadfile

# the guide (mkdocs.yml, docs/): a broken link, a missing page or an unknown anchor fails
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(VPY) -m mkdocs build --strict -d site

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy swarm tracker miner deploy operator/swarm_operator

bench: $(STAMP)
	$(VPY) -m pip install -q -e ".[test,bench]"
	$(VPY) bench/sim_speed.py
	$(VPY) bench/tracker_speed.py
	$(VPY) bench/policy_speed.py
	$(VPY) bench/miner_speed.py
	$(VPY) bench/recorder_load.py
	$(VPY) bench/bus_speed.py
	$(VPY) bench/ros2_drive.py --skip-game
