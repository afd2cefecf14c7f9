#!/usr/bin/env bash
# Runs traction in a project-local virtual environment, creating it on first use.
#   bash run.sh                 the main job (see README)
#   bash run.sh <command> ...   any traction command, for example: bash run.sh estimate --help
# The set-up happens in this checkout; the command runs in the folder it was called from, so
# relative paths (logs, scenario files, -o folders, PYTHONPATH=.) mean what they say there.
set -euo pipefail
here="$(CDPATH='' cd -- "$(dirname -- "$0")" >/dev/null && pwd)"
VENV="$(CDPATH='' cd -- "$here" >/dev/null && source scripts/venv.sh && ensure_venv "" \
  && CDPATH='' cd -- "$VENV" >/dev/null && pwd)"
if [ "$#" -eq 0 ]; then
  set -- compare incline-20 --seeds 5 --workers 2
fi
exec "$VENV/bin/traction" "$@"
