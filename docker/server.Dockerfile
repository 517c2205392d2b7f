# catchsim scene server: headless PyBullet over zenoh (7447) and HTTP (8000).
# Build from the repository root:  docker build -f docker/server.Dockerfile -t catchsim-server .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /opt/catchsim
COPY pyproject.toml README.md constraints.txt ./
COPY catchsim_server ./catchsim_server
COPY clients ./clients
COPY scenes ./scenes
# The server needs no torch: the base install is enough.
RUN pip install .

EXPOSE 7447 8000
# Inside a container the server must listen beyond loopback to be reachable from other
# containers; that is the one place catchsim binds 0.0.0.0, and it is explicit here.
ENTRYPOINT ["catchsim-server"]
CMD ["--scene", "catch_6dof", "--http", "0.0.0.0:8000", "--listen", "tcp/0.0.0.0:7447"]
HEALTHCHECK --interval=5s --timeout=3s --retries=20 \
  CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=2)"
