#!/usr/bin/env bash
# Regenerate the pinned dependency locks from pyproject.toml (run after changing any
# dependency there, and commit the two files):
#   requirements-test.lock  runtime + [test] extras: what scripts/test.sh (and so CI) installs
#   requirements.lock       runtime only: what scripts/serve.sh and docker/Dockerfile install
# Both are resolved once for every Python >= 3.10 and every platform (uv's universal
# mode, with environment markers where versions must differ); the runtime lock is
# constrained to the test lock, so the two never disagree on a version.
# `pip install .` (users) still reads the ranges in pyproject.toml.
# Options: pass --upgrade to move every pin to the newest allowed version (default:
# keep existing pins where still allowed, add what is new).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
TOOLS="${PIDLAB_LOCK_VENV:-$ROOT/.venv-lock}"
PY="${PYTHON:-python3}"
if [ ! -x "$TOOLS/bin/uv" ]; then
  echo "==> installing uv into $TOOLS"
  "$PY" -m venv "$TOOLS"
  "$TOOLS/bin/python" -m pip install --quiet uv
fi
cd "$ROOT"
compile=("$TOOLS/bin/uv" pip compile pyproject.toml --universal --python-version 3.10
         --no-emit-package pidlab --custom-compile-command "bash scripts/lock.sh" "$@")
echo "==> requirements-test.lock"
"${compile[@]}" --extra test -o requirements-test.lock
echo "==> requirements.lock"
"${compile[@]}" -c requirements-test.lock -o requirements.lock
