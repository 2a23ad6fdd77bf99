# Shared by serve.sh and test.sh: create .venv and install pidlab into it (not editable,
# so what is tested is what `pip install .` gives a user). Sourced, not run.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${PIDLAB_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"

if [ ! -x "$VENV/bin/python" ]; then
  echo "==> creating $VENV"
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --upgrade pip
install_pidlab() {  # $1: extras, e.g. "[test]" or ""
  echo "==> installing pidlab$1 into $VENV"
  # --force-reinstall --no-deps of pidlab itself picks up local edits; deps are cached.
  "$VENV/bin/python" -m pip install --quiet "$ROOT$1"
  "$VENV/bin/python" -m pip install --quiet --no-deps --force-reinstall "$ROOT"
}
