# syntax=docker/dockerfile:1
#
# pidlab teaching-lab image.
#
#   docker build -f docker/Dockerfile -t pidlab .                       (from the repo root)
#   podman build --format docker -f docker/Dockerfile -t pidlab .        (docker format keeps HEALTHCHECK)
#
# BASE_IMAGE may be any glibc Linux image that has python3 (>= 3.10) with its venv
# module, or a bare Debian/Ubuntu image: python3 + python3-venv are then installed
# with apt in the first step. See docs/instructors.md.
# Build context: the repository root, filtered by docker/Dockerfile.dockerignore.
ARG BASE_IMAGE=python:3.12-slim
FROM ${BASE_IMAGE}

# Images made with `podman import` carry no PATH, so set a complete one.
ENV PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LANG=C.UTF-8 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore

# 1. Python (only when the base lacks it) and the unprivileged user.
RUN set -eu; \
    if ! command -v python3 >/dev/null 2>&1 || ! python3 -c 'import venv, ensurepip' >/dev/null 2>&1; then \
        if ! command -v apt-get >/dev/null 2>&1; then \
            echo "BASE_IMAGE has no usable python3 (with venv) and no apt-get to install it" >&2; exit 1; \
        fi; \
        apt-get update; \
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
            python3 python3-venv ca-certificates; \
        rm -rf /var/lib/apt/lists/*; \
    fi; \
    python3 -c 'import sys; assert sys.version_info >= (3, 10), sys.version'; \
    if command -v useradd >/dev/null 2>&1; then \
        groupadd --gid 10001 pidlab; \
        useradd --no-log-init --uid 10001 --gid 10001 --home-dir /home/pidlab --create-home \
            --shell /usr/sbin/nologin pidlab; \
    else \
        addgroup -S -g 10001 pidlab; \
        adduser -S -D -u 10001 -G pidlab -h /home/pidlab -s /sbin/nologin pidlab; \
    fi; \
    python3 -m venv /opt/venv; \
    mkdir -p /data /opt/pidlab; \
    chown 10001:10001 /data

# 2. Dependencies, in their own layer, pinned by requirements.lock (scripts/lock.sh
#    regenerates it): images built on different days get the same numpy, numba and
#    plotly, and editing the code does not reinstall them.
WORKDIR /src
COPY requirements.lock /src/requirements.lock
RUN --mount=type=secret,id=ca,required=false \
    set -eu; \
    if [ -f /run/secrets/ca ]; then export PIP_CERT=/run/secrets/ca; fi; \
    pip install --upgrade pip; \
    pip install -r /src/requirements.lock

# 3. The code itself.
COPY pyproject.toml README.md /src/
COPY backend /src/backend
COPY frontend /src/frontend
COPY examples /src/examples
RUN --mount=type=secret,id=ca,required=false \
    set -eu; \
    if [ -f /run/secrets/ca ]; then export PIP_CERT=/run/secrets/ca; fi; \
    pip install --no-deps --force-reinstall /src; \
    pip check; \
    cd /; rm -rf /src; \
    pidlab --help >/dev/null

# 4. Warm numba's on-disk cache (and every import) so the first student does not
#    wait for compilation. The entrypoint copies this cache to a writable place.
COPY --chmod=0755 docker/entrypoint.sh /usr/local/bin/pidlab-entrypoint
COPY --chmod=0755 docker/warmup.sh /opt/pidlab/warmup.sh
RUN set -eu; \
    NUMBA_CACHE_DIR=/opt/pidlab/numba-cache MPLCONFIGDIR=/opt/pidlab/matplotlib \
        /opt/pidlab/warmup.sh; \
    chmod -R a+rX /opt/pidlab

ENV PYTHONDONTWRITEBYTECODE=1 \
    PIDLAB_HOST=0.0.0.0 \
    PIDLAB_PORT=8000 \
    PIDLAB_DATA_DIR=/data \
    PIDLAB_WARM_CACHE=/opt/pidlab/numba-cache \
    NUMBA_CACHE_DIR=/tmp/pidlab/numba-cache \
    MPLCONFIGDIR=/tmp/pidlab/matplotlib

USER 10001:10001
WORKDIR /data
VOLUME /data
EXPOSE 8000

HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD python3 -c "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/api/health' % os.environ.get('PIDLAB_PORT', '8000'), timeout=4)" || exit 1

ENTRYPOINT ["/usr/local/bin/pidlab-entrypoint"]
CMD ["pidlab", "serve"]
