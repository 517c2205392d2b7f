# A containerised test run: the server in one container, the test suite in another.
#   CATCHSIM_TOKEN=$(python3 -c 'import secrets; print(secrets.token_hex(16))') \
#     docker compose -f docker/compose.yaml up --build --exit-code-from tests
# The server's ports are published on the host's loopback only (127.0.0.1:8000 HTTP,
# 127.0.0.1:7447 zenoh, 127.0.0.1:23000 CoppeliaSim's ZMQ remote API), and every call must present CATCHSIM_TOKEN.
# zenoh scouting is multicast-free: the tests connect to the server's endpoint explicitly,
# since multicast does not cross the bridge network.
name: catchsim
services:
  server:
    build:
      context: ..
      dockerfile: docker/server.Dockerfile
    command: ["--scene", "catch_6dof", "--seed", "3"]
    environment:
      CATCHSIM_TOKEN: ${CATCHSIM_TOKEN:?set CATCHSIM_TOKEN to the token every call must present}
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
      CATCHSIM_SERVER_TOKEN: ${CATCHSIM_TOKEN:?set CATCHSIM_TOKEN to the token every call must present}
    command: ["-q"]
