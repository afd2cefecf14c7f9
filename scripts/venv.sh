# Sourced by run.sh and test.sh: make sure .venv exists and holds this checkout's package.
# The install is redone whenever pyproject.toml changes (or the extras asked for do).
VENV="${TRACTION_VENV:-.venv}"

# The interpreter: $PYTHON if set, else the first of python3, python3.13, python3.12 and
# python3.11 on PATH that is at least 3.11.
_python_ok() {
  "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null
}
if [ -n "${PYTHON:-}" ]; then
  if ! _python_ok "$PYTHON"; then
    echo "traction needs Python >= 3.11; PYTHON='$PYTHON' is $("$PYTHON" --version 2>&1)." >&2
    exit 1
  fi
else
  for candidate in python3 python3.13 python3.12 python3.11; do
    if command -v "$candidate" >/dev/null 2>&1 && _python_ok "$candidate"; then
      PYTHON="$candidate"
      break
    fi
  done
  if [ -z "${PYTHON:-}" ]; then
    echo "traction needs Python >= 3.11; python3 is $(python3 --version 2>&1)." \
      "Install Python 3.11 or newer, or set PYTHON=/path/to/python3.11." >&2
    exit 1
  fi
fi

# A usable environment: its interpreter runs, is new enough and has pip.
_venv_ok() {
  "$VENV/bin/python" -c 'import sys, pip; sys.exit(0 if sys.version_info >= (3, 11) else 1)' \
    2>/dev/null
}

ensure_venv() {
  local extras="$1"
  if ! _venv_ok; then
    if [ -e "$VENV" ] && [ ! -f "$VENV/pyvenv.cfg" ] && [ -n "$(ls -A "$VENV" 2>/dev/null)" ]; then
      echo "$VENV exists but is not a virtual environment; remove it or set TRACTION_VENV." >&2
      exit 1
    fi
    if [ -e "$VENV" ]; then
      echo "recreating $VENV (broken, without pip, or made by an older Python) ..." >&2
    else
      echo "creating $VENV ..." >&2
    fi
    if ! "$PYTHON" -m venv --clear "$VENV" || ! _venv_ok; then
      rm -rf "$VENV"
      echo "could not create a virtual environment with pip using $PYTHON -m venv" \
        "(on Debian or Ubuntu: apt install python3-venv)." >&2
      exit 1
    fi
  fi
  local spec="."
  [ -n "$extras" ] && spec=".[$extras]"
  local stamp="$VENV/.traction-install"
  local hash want
  hash="$(sha256sum < pyproject.toml | cut -c1-16)"
  want="$hash $extras"
  if [ ! -f "$stamp" ] || ! grep -qxF "$want" "$stamp"; then
    echo "installing traction$([ -n "$extras" ] && echo " with [$extras]") into $VENV ..." >&2
    "$VENV/bin/python" -m pip install --quiet --upgrade pip >&2
    "$VENV/bin/python" -m pip install --quiet -e "$spec" >&2
    # Keep only the installs made from this pyproject.toml, then record this one.
    { grep "^$hash " "$stamp" 2>/dev/null || true; echo "$want"; } > "$stamp.new"
    mv "$stamp.new" "$stamp"
  fi
}
