# The README's quick start: `make demo` and `make test`. Both install what they
# need first (Python packages from PyPI into the current interpreter).
PYTHON ?= python3
STAMP := .make-installed

.PHONY: demo test install system-deps lint bench

$(STAMP): pyproject.toml
	$(PYTHON) -m pip install -q -e '.[test]'
	@touch $(STAMP)

install: $(STAMP)

# Debian packages the browser, WEKA and network-namespace tests use (run as root)
system-deps:
	apt-get update -q
	DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium weka iproute2 gcc

demo: $(STAMP)
	$(PYTHON) -m swarm.cli demo --out report

test: $(STAMP)
	$(PYTHON) -m pytest -q

lint: $(STAMP)
	ruff check .
	mypy swarm tracker miner deploy operator/swarm_operator

bench: $(STAMP)
	$(PYTHON) bench/sim_speed.py
	$(PYTHON) bench/tracker_speed.py
	$(PYTHON) bench/policy_speed.py
	$(PYTHON) bench/miner_speed.py
	$(PYTHON) bench/recorder_load.py
