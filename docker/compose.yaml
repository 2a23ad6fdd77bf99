# pidlab for a teaching lab:  docker compose -f docker/compose.yaml up -d --build
# (podman-compose reads the same file). See docs/instructors.md.
name: pidlab

services:
  pidlab:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE_IMAGE: python:3.12-slim
    image: pidlab:latest
    restart: unless-stopped
    ports:
      - "8000:8000"
    read_only: true
    tmpfs:
      - /tmp
    volumes:
      - pidlab-data:/data
    environment:
      PIDLAB_HOST: 0.0.0.0
      PIDLAB_PORT: "8000"
      # Ask students for a class code before they can use the API:
      # PIDLAB_ACCESS_CODE: choose-a-class-code
      # The instructor's own code (set it explicitly; the access code is not one):
      # PIDLAB_INSTRUCTOR_CODE: choose-an-instructor-code
      # Limits (defaults shown):
      # PIDLAB_MAX_RUNNING: "2"
      # PIDLAB_MAX_QUEUED: "100"
      # PIDLAB_MAX_PER_USER: "3"
      # PIDLAB_RATE: "20"
      # Sweeps and robustness studies run on Dask: an embedded local cluster (one worker
      # process per core) unless this names a scheduler, e.g. the "dask" profile below:
      #   PIDLAB_DASK_SCHEDULER=tcp://dask-scheduler:8786 docker compose --profile dask up -d
      PIDLAB_DASK_SCHEDULER: ${PIDLAB_DASK_SCHEDULER:-}
      # PIDLAB_MAX_SWEEP_POINTS: "20000"   # grid points one person may have outstanding

  # -- optional: a Dask cluster from the same image (docker compose --profile dask ...) --
  dask-scheduler:
    image: pidlab:latest
    profiles: [dask]
    restart: unless-stopped
    read_only: true
    tmpfs:
      - /tmp
      - /data
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]

  dask-worker:
    image: pidlab:latest
    profiles: [dask]
    restart: unless-stopped
    read_only: true
    tmpfs:
      - /tmp
      - /data
    depends_on: [dask-scheduler]
    # one single-threaded worker per replica (the Python glue of a session holds the GIL)
    command: ["dask", "worker", "tcp://dask-scheduler:8786", "--nthreads", "1",
              "--no-dashboard", "--local-directory", "/tmp/dask"]
    deploy:
      replicas: ${PIDLAB_DASK_WORKERS:-2}

volumes:
  pidlab-data:
