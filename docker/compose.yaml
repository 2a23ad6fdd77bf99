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

volumes:
  pidlab-data:
