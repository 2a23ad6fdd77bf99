#!/usr/bin/env bash
# Install everything the tests need and run the whole suite: lint, types, unit, API,
# browser (Chromium) and container (podman) tests. Extra args go to pytest.
source "$(dirname "$0")/_setup.sh"

# System packages: Debian's Chromium for the browser tests, podman/runc/debootstrap for
# the image test (built from a local debootstrap base: no image registry is reachable).
# Installed only when missing.
need=()
command -v chromium >/dev/null 2>&1 || need+=(chromium)
command -v podman >/dev/null 2>&1 || need+=(podman)
command -v runc >/dev/null 2>&1 || need+=(runc)
command -v debootstrap >/dev/null 2>&1 || need+=(debootstrap)
command -v npm >/dev/null 2>&1 || need+=(nodejs npm)  # eslint and node --test for frontend/
if [ ${#need[@]} -gt 0 ]; then
  echo "==> installing system packages: ${need[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
    "${need[@]}" ca-certificates fonts-liberation >/dev/null
fi

install_pidlab test
cd "$ROOT"
echo "==> ruff"
"$VENV/bin/ruff" check backend tests bench
echo "==> mypy"
"$VENV/bin/mypy"
echo "==> eslint, node --test (frontend/)"
[ -d node_modules ] || npm ci --no-audit --no-fund
npx --no-install eslint frontend tests/js eslint.config.js
node --test tests/js/
echo "==> pytest"
mkdir -p artifacts
exec "$VENV/bin/python" -m pytest "$@"
