# catchsim test runner: the client, the learning extra and pytest, run against the server
# container named in CATCHSIM_SERVER_ZENOH / CATCHSIM_SERVER_HTTP (and CATCHSIM_SERVER_TOKEN
# when the server has a token; see compose.yaml).
# The base is pinned to a patch release; pin its digest too where a registry can be reached.
FROM python:3.11.13-slim-bookworm

# torch: PyPI's default torch wheel for x86_64 is a multi-GB CUDA build, so the CPU build
# (torch==2.13.0 from constraints.txt) comes from PyTorch's CPU index by default. Pass
# --build-arg TORCH_INDEX_URL= (empty) to take PyPI's default build instead.
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /opt/catchsim
COPY pyproject.toml README.md constraints.txt ./
COPY catchsim_server ./catchsim_server
COPY clients ./clients
COPY scenes ./scenes
RUN if [ -n "$TORCH_INDEX_URL" ]; then \
        pip install -c constraints.txt --index-url "$TORCH_INDEX_URL" torch; \
    fi \
 && pip install -c constraints.txt ".[learn,dev,gym,view]"
COPY tests ./tests
COPY docs ./docs
COPY benchmarks ./benchmarks
ENTRYPOINT ["python", "-m", "pytest"]
CMD ["-q"]
