# The same run with no token, for a closed network where anyone who can reach the server
# may drive it: the server must be told so explicitly (--allow-unauthenticated), since it
# listens on 0.0.0.0 inside its container and refuses to without a token otherwise.
#   docker compose -f docker/compose.open.yaml up --build --exit-code-from tests
# Prefer docker/compose.yaml, which requires CATCHSIM_TOKEN.
name: catchsim-open
services:
  server:
    build:
      context: ..
      dockerfile: docker/server.Dockerfile
    command: ["--allow-unauthenticated", "--scene", "catch_6dof", "--seed", "3"]
    environment:
      CATCHSIM_HTTP_PORT: "8000"
      CATCHSIM_ZENOH_PORT: "7447"
      CATCHSIM_ZMQ_PORT: "23000"
    ports:
      - "127.0.0.1:8000:8000"
      - "127.0.0.1:7447:7447"
      - "127.0.0.1:23000:23000"
  tests:
    build:
      context: ..
      dockerfile: docker/tests.Dockerfile
    depends_on:
      server:
        condition: service_healthy
    environment:
      CATCHSIM_SERVER_ZENOH: tcp/server:7447
      CATCHSIM_SERVER_HTTP: http://server:8000
    command: ["-q"]
