# A containerised test run: the server in one container, the test suite in another.
#   docker compose -f docker/compose.yaml up --build --exit-code-from tests
# zenoh scouting is multicast-free: the tests connect to the server's endpoint explicitly,
# since multicast does not cross the bridge network.
name: catchsim
services:
  server:
    build:
      context: ..
      dockerfile: docker/server.Dockerfile
    command: ["--scene", "catch_6dof", "--seed", "3", "--http", "0.0.0.0:8000",
              "--listen", "tcp/0.0.0.0:7447"]
    expose: ["7447", "8000"]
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
