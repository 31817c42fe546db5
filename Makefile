# tireforce: the single entry point. `make demo` and `make test` set themselves up.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.installed-docs

.PHONY: demo test lint typecheck unit socketcan bench bench-fleet docs reference validation-docs clean

$(BIN)/python:
	$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11) and "tireforce needs Python >= 3.11")'
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,report,fleet]'
	touch $(STAMP)

$(DOCS_STAMP): pyproject.toml $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[docs]'
	touch $(DOCS_STAMP)

# The default scenario streamed over python-can's virtual bus at 10x; `make clean` removes build/.
demo: $(STAMP)
	$(BIN)/tireforce demo --config config/tireforce.yaml --plot build/demo/forces.png

# The host tiers, then the SocketCAN tier (on vcan0, in a VM where there is none).
test: lint typecheck unit socketcan

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks docs_hooks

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

# The documentation site into build/site, strictly: a broken link or anchor, a page missing
# from the nav or any other warning fails. First the check that the generated reference
# pages are current and that the tutorials' commands print what they show.
docs: $(DOCS_STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider tests/test_reference_pages.py \
	    tests/test_profile_reference.py tests/test_docs_commands.py tests/test_docs_mathml.py
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# Regenerate docs/reference/*.md from their sources (src/tireforce/reference_pages.py).
reference: $(STAMP)
	$(BIN)/tireforce reference all --out docs/reference

# Regenerate docs/explanation/validation-results/ (tireforce validate, dated, with the
# commit; a few minutes on 2 cores).
validation-docs: $(STAMP)
	$(BIN)/python benchmarks/validation_docs.py

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache .mypy_cache .ruff_cache
