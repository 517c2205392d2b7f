# catchsim scene server: headless PyBullet over zenoh, HTTP and CoppeliaSim's ZMQ remote API.
# Build from the repository root:  docker build -f docker/server.Dockerfile -t catchsim-server .
# Run:  docker run -e CATCHSIM_TOKEN=... -p 127.0.0.1:8000:8000 -p 127.0.0.1:7447:7447 \
#         -p 127.0.0.1:23000:23000 catchsim-server
# Open: docker run -p 127.0.0.1:8000:8000 -p 127.0.0.1:7447:7447 catchsim-server \
#         --allow-unauthenticated --scene catch_6dof
# The base is pinned to a patch release; pin its digest too (python:3.11.13-slim-bookworm@sha256:...)
# where a registry can be reached to resolve it.
FROM python:3.11.13-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    CATCHSIM_HTTP_PORT=8000 CATCHSIM_ZENOH_PORT=7447 CATCHSIM_ZMQ_PORT=23000
WORKDIR /opt/catchsim
COPY pyproject.toml README.md constraints.txt ./
COPY catchsim_server ./catchsim_server
COPY clients ./clients
COPY scenes ./scenes
# The server needs no torch: the base install is enough.
RUN pip install -c constraints.txt .

EXPOSE ${CATCHSIM_ZENOH_PORT} ${CATCHSIM_HTTP_PORT} ${CATCHSIM_ZMQ_PORT}
# Inside a container the server must listen beyond loopback to be reachable from other
# containers and published ports; that is the one place catchsim binds 0.0.0.0. The ports
# come from the environment so the health check below probes the one the server serves.
# Set CATCHSIM_TOKEN: without it the server refuses to start (it would serve anyone who
# reaches it), unless the command says --allow-unauthenticated (docker/compose.open.yaml).
ENTRYPOINT ["/bin/sh", "-c", "exec catchsim-server --http \"0.0.0.0:${CATCHSIM_HTTP_PORT}\" --listen \"tcp/0.0.0.0:${CATCHSIM_ZENOH_PORT}\" --zmq \"0.0.0.0:${CATCHSIM_ZMQ_PORT}\" \"$@\"", "catchsim-server"]
CMD ["--scene", "catch_6dof"]
# /health needs no token; the probe reads the port the server was started on.
HEALTHCHECK --interval=5s --timeout=3s --retries=20 \
  CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ['CATCHSIM_HTTP_PORT'] + '/health', timeout=2)"]
