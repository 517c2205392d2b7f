# catchsim test runner: the client, the learning extra and pytest, run against the server
# container named in CATCHSIM_SERVER_ZENOH / CATCHSIM_SERVER_HTTP (see compose.yaml).
# torch: PyPI's default torch wheel for x86_64 is a multi-GB CUDA build. Pass
# --build-arg TORCH_INDEX_URL=<a CPU-only torch wheel index> to take the CPU build instead.
FROM python:3.11-slim

ARG TORCH_INDEX_URL=""
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /opt/catchsim
COPY pyproject.toml README.md constraints.txt ./
COPY catchsim_server ./catchsim_server
COPY clients ./clients
COPY scenes ./scenes
RUN if [ -n "$TORCH_INDEX_URL" ]; then \
        pip install --index-url "$TORCH_INDEX_URL" "torch==2.13.0"; \
    fi \
 && pip install -c constraints.txt ".[learn,dev]"
COPY tests ./tests
COPY docs ./docs
COPY benchmarks ./benchmarks
ENTRYPOINT ["python", "-m", "pytest"]
CMD ["-q"]
