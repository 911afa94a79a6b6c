#!/usr/bin/env bash
# Rewrite the regression gate's baselines (tests/regression/baselines/<recording>.json) by running
# the whole pipeline with tests/regression/config.yaml on every sample recording (or on the ones
# named: scripts/update_baselines.sh single_flow.bag). Review the diff before committing it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PY:-.venv/bin/python}"
exec "$PY" -m tests.regression.gate --update "$@"
