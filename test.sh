#!/usr/bin/env bash
# Runs the test suite in a project-local virtual environment, creating it on first use.
#   bash test.sh              the CI suite (long simulations marked slow are left out)
#   bash test.sh -m slow      only the long simulations
#   bash test.sh <pytest args>
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
ensure_venv "test"
if [ "$#" -eq 0 ]; then
  set -- -m "not slow"
fi
exec "$VENV/bin/python" -m pytest "$@"
