# Two entry points (see README): `make demo` runs the main job on a bundled
# sample recording, `make test` runs the test suite. Each sets itself up.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
FIPP := $(VENV)/bin/fipp
STAMP := $(VENV)/.fipp-installed
SAMPLE ?= sample_data/single_flow.bag
OUT ?= out/demo

.PHONY: demo test lint setup baselines clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh $(VENV)
	touch $(STAMP)

demo: $(STAMP)
	$(FIPP) run $(SAMPLE) -o $(OUT)

# lint and types first (pyproject.toml configures both; docs/development.md says why), then the suite
test: lint
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check fipp_cli tests benchmarks scripts
	$(VENV)/bin/mypy

# rewrite tests/regression/baselines/ from the current code (review the diff, then commit)
baselines: $(STAMP)
	bash scripts/update_baselines.sh

clean:
	rm -rf $(VENV) out .pytest_cache
