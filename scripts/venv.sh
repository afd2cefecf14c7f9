# Sourced by run.sh and test.sh: make sure .venv exists and holds this checkout's package.
# The install is redone whenever pyproject.toml changes (or the extras asked for do).
VENV="${TRACTION_VENV:-.venv}"
PYTHON="${PYTHON:-python3}"

ensure_venv() {
  local extras="$1"
  if ! "$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null; then
    echo "traction needs Python >= 3.11; '$PYTHON' is $("$PYTHON" --version 2>&1). Set PYTHON=/path/to/python3.11." >&2
    exit 1
  fi
  if [ ! -x "$VENV/bin/python" ]; then
    echo "creating $VENV ..." >&2
    "$PYTHON" -m venv "$VENV"
  fi
  local spec="."
  [ -n "$extras" ] && spec=".[$extras]"
  local stamp="$VENV/.traction-install"
  local want
  want="$(cat pyproject.toml | sha256sum | cut -c1-16) $extras"
  if [ ! -f "$stamp" ] || ! grep -qxF "$want" "$stamp"; then
    echo "installing traction$([ -n "$extras" ] && echo " with [$extras]") into $VENV ..." >&2
    "$VENV/bin/python" -m pip install --quiet --upgrade pip >&2
    "$VENV/bin/python" -m pip install --quiet -e "$spec" >&2
    echo "$want" >> "$stamp"
  fi
}
