#!/usr/bin/env bash
# Runs traction in a project-local virtual environment, creating it on first use.
#   bash run.sh                 the main job (see README)
#   bash run.sh <command> ...   any traction command, for example: bash run.sh estimate --help
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
ensure_venv ""
if [ "$#" -eq 0 ]; then
  set -- compare incline-20 --seeds 5 --workers 2
fi
exec "$VENV/bin/traction" "$@"
