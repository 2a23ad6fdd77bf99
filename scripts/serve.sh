#!/usr/bin/env bash
# Install pidlab into .venv and start the dashboard at http://127.0.0.1:8000/ (args go to `pidlab serve`).
source "$(dirname "$0")/_setup.sh"
install_pidlab ""
exec "$VENV/bin/pidlab" serve "$@"
