#!/bin/sh
# Run at image build time: one small job of each kind through `pidlab run`, so that
# numba compiles (and caches to $NUMBA_CACHE_DIR) every kernel a student's first
# probe, simulation or learning session needs, and every module is imported once.
set -eu
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export PIDLAB_DATA_DIR="$work/data"   # keep anything a job might store out of the image
echo '{"kind": "probe", "plant": "catamaran"}' > "$work/probe.json"
echo '{"kind": "simulation", "plant": "catamaran"}' > "$work/simulation.json"
echo '{"kind": "session", "plant": "catamaran", "max_episodes": 2}' > "$work/session.json"
for job in probe simulation session; do
    start=$(date +%s)
    pidlab run "$work/$job.json" --out "$work/$job.out.json"
    echo "warmup: $job took $(( $(date +%s) - start )) s" >&2
done
# The engine for every plant kind (what the server also runs at start-up), and the
# web app's imports (fails the build early if the server cannot start).
python3 -c 'from pidlab.core import jobs; jobs.warmup(); import pidlab.api.main'
ls -la "${NUMBA_CACHE_DIR:-/nonexistent}" >&2 || true
