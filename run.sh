#!/usr/bin/env bash
# Runs traction in a project-local virtual environment, creating it on first use.
#   bash run.sh                 the main job (see README)
#   bash run.sh <command> ...   any traction command, for example: bash run.sh estimate --help
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
ensure_venv ""
if [ "$#" -eq 0 ]; then
  set -- bench estimation
fi
exec "$VENV/bin/traction" "$@"
