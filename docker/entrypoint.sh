#!/bin/sh
# pidlab container entrypoint.
#
# The image runs with a read-only root filesystem, but numba needs a writable cache
# directory (it refuses to cache into a read-only one) and matplotlib a writable
# config dir. The caches warmed at build time live under /opt/pidlab; copy them to
# the writable place named by NUMBA_CACHE_DIR / MPLCONFIGDIR (a tmpfs on /tmp by
# default), falling back to the data volume when /tmp is not writable.
# Copies keep their validity: numba keys its index on the source file's stamp,
# which is the same file in the image.
set -eu

log() { echo "pidlab-entrypoint: $*" >&2; }

# usable DIR -> 0 when DIR can be created and written
usable() { mkdir -p "$1" 2>/dev/null && [ -w "$1" ]; }

prepare() {  # prepare VAR WARM_DIR FALLBACK
    var=$1 warm=$2 fallback=$3
    eval "dir=\${$var:-}"
    if [ -z "$dir" ] || ! usable "$dir"; then
        if usable "$fallback"; then
            log "${dir:-$var unset} is not writable, using $fallback (mount a tmpfs on /tmp to avoid this)"
            dir=$fallback
        else
            log "warning: no writable directory for $var (tried ${dir:-nothing} and $fallback);" \
                "run with --tmpfs /tmp"
            return 0
        fi
    fi
    export "$var=$dir"
    # Copy the warm cache once (a restarted container keeps its tmpfs only if it is
    # the same container; either way an existing copy is left alone).
    if [ -d "$warm" ] && [ -z "$(ls -A "$dir" 2>/dev/null)" ]; then
        cp -R --preserve=timestamps "$warm/." "$dir/" 2>/dev/null \
            || cp -R "$warm/." "$dir/" \
            || log "warning: could not copy $warm to $dir"
    fi
}

data=${PIDLAB_DATA_DIR:-/data}
if ! usable "$data"; then
    log "error: the data folder $data is not writable by uid $(id -u)." \
        "A host folder mounted there must be writable by uid 10001 (chown 10001:10001 DIR)," \
        "or use a named volume."
    exit 1
fi
prepare NUMBA_CACHE_DIR "${PIDLAB_WARM_CACHE:-/opt/pidlab/numba-cache}" "$data/.cache/numba"
prepare MPLCONFIGDIR /opt/pidlab/matplotlib "$data/.cache/matplotlib"


exec "$@"
