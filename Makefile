# tireforce: the single entry point. `make demo` and `make test` set themselves up.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint typecheck unit socketcan bench bench-fleet clean

$(BIN)/python:
	$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11) and "tireforce needs Python >= 3.11")'
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,report,fleet]'
	touch $(STAMP)

# The default scenario streamed over python-can's virtual bus at 10x; `make clean` removes build/.
demo: $(STAMP)
	$(BIN)/tireforce demo --config config/tireforce.yaml --plot build/demo/forces.png

# The host tiers, then the SocketCAN tier (on vcan0, in a VM where there is none).
test: lint typecheck unit socketcan

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

typecheck: $(STAMP)
	$(BIN)/mypy

unit: $(STAMP)
	$(BIN)/python -m pytest -m "not socketcan"

# vcan0 here or in a virtme-ng VM; installs the VM's packages where missing (root, apt).
socketcan: $(STAMP)
	$(BIN)/python tests/socketcan_tier.py

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_estimator.py
	$(BIN)/python benchmarks/bench_logs.py
	$(BIN)/python benchmarks/bench_replay.py
	$(BIN)/python benchmarks/bench_daemon.py

# tireforce batch on 1 and 2 workers, task overhead and memory, the whole-process replay
# (a few minutes; docs/how-to/fleet.md "Benchmarks").
bench-fleet: $(STAMP)
	$(BIN)/python benchmarks/bench_fleet.py

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache .mypy_cache .ruff_cache
