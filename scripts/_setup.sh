# Shared by serve.sh and test.sh: create .venv and install pidlab into it (not editable,
# so what is tested is what `pip install .` gives a user). Sourced, not run.
# Dependencies come from the pinned locks (scripts/lock.sh regenerates them), so every
# machine, CI run and image gets the same versions; pidlab itself is installed on top
# with --no-deps.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${PIDLAB_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"

if [ ! -x "$VENV/bin/python" ]; then
  echo "==> creating $VENV"
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --upgrade pip
install_pidlab() {  # $1: "test" for the test tools too, "" for the server only
  local lock="$ROOT/requirements.lock"
  case "${1:-}" in test | "[test]") lock="$ROOT/requirements-test.lock" ;; esac
  echo "==> installing $(basename "$lock") and pidlab into $VENV"
  "$VENV/bin/python" -m pip install --quiet -r "$lock"
  # --force-reinstall of pidlab itself picks up local edits; its deps are the lock's.
  "$VENV/bin/python" -m pip install --quiet --no-deps --force-reinstall "$ROOT"
  if ! "$VENV/bin/python" -m pip check >/dev/null 2>&1; then
    "$VENV/bin/python" -m pip check >&2 || true
    echo "==> the installed locks do not satisfy pyproject.toml: run 'bash scripts/lock.sh'" \
         "and commit requirements*.lock" >&2
    return 1
  fi
}
