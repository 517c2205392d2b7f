"""Static checks of what cannot run here: docker files, the docs generated from code."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import yaml

from catchsim_server.apidoc import command_table, reference
from catchsim_server.cli import TOKEN_ENV, build_parser

ROOT = Path(__file__).resolve().parents[1]


def _dockerfile(name: str) -> str:
    return (ROOT / "docker" / name).read_text()


def _compose(name: str = "compose.yaml") -> dict:
    return yaml.safe_load((ROOT / "docker" / name).read_text())


def _env_defaults(dockerfile: str) -> dict[str, str]:
    """``ENV`` values of a Dockerfile (``KEY=VALUE`` pairs, continuation lines joined)."""
    text = dockerfile.replace("\\\n", " ")
    pairs = " ".join(re.findall(r"^ENV (.+)$", text, re.M))
    return dict(item.split("=", 1) for item in shlex.split(pairs))


def _server_argv(environment: dict[str, str], command: list[str]) -> list[str]:
    """The arguments the server image's entrypoint hands catchsim-server, as sh would."""
    entrypoint = json.loads(
        re.search(r"^ENTRYPOINT (\[.*\])$", _dockerfile("server.Dockerfile"), re.M)[1]
    )
    assert entrypoint[:2] == ["/bin/sh", "-c"] and entrypoint[3] == "catchsim-server"
    script = re.sub(r"\$\{(\w+)\}", lambda m: environment[m[1]], entrypoint[2])
    words = shlex.split(script)
    assert words[:2] == ["exec", "catchsim-server"] and words[-1] == "$@"
    return words[2:-1] + command


def test_compose_file_is_consistent() -> None:
    compose = _compose()
    services = compose["services"]
    assert set(services) == {"server", "tests"}
    for svc in services.values():
        context = (ROOT / "docker" / svc["build"]["context"]).resolve()
        assert context == ROOT
        assert (context / svc["build"]["dockerfile"]).is_file()
    server_env = {
        **_env_defaults(_dockerfile("server.Dockerfile")),
        **services["server"]["environment"],
    }
    args = build_parser().parse_args(_server_argv(server_env, services["server"]["command"]))
    env = services["tests"]["environment"]
    conftest = (ROOT / "tests" / "conftest.py").read_text()
    for key in env:
        assert key in conftest
    assert env["CATCHSIM_SERVER_ZENOH"] == f"tcp/server:{server_env['CATCHSIM_ZENOH_PORT']}"
    assert args.listen == [f"tcp/0.0.0.0:{server_env['CATCHSIM_ZENOH_PORT']}"]
    assert args.zmq == ("0.0.0.0", int(server_env["CATCHSIM_ZMQ_PORT"]))
    assert env["CATCHSIM_SERVER_HTTP"] == f"http://server:{args.http[1]}"
    assert services["tests"]["depends_on"]["server"]["condition"] == "service_healthy"


def test_compose_publishes_on_loopback_and_requires_the_token() -> None:
    services = _compose()["services"]
    ports = services["server"]["ports"]
    assert sorted(ports) == ["127.0.0.1:23000:23000", "127.0.0.1:7447:7447", "127.0.0.1:8000:8000"]
    assert "ports" not in services["tests"]
    # the server reads CATCHSIM_TOKEN; compose refuses to start without it, and the tests
    # present the same value
    required = re.compile(r"^\$\{CATCHSIM_TOKEN:\?.+\}$")
    assert required.match(services["server"]["environment"]["CATCHSIM_TOKEN"])
    assert required.match(services["tests"]["environment"]["CATCHSIM_SERVER_TOKEN"])
    assert TOKEN_ENV == "CATCHSIM_TOKEN"


def test_health_check_probes_the_configured_port() -> None:
    server = _dockerfile("server.Dockerfile")
    joined = server.replace("\\\n", " ")
    check = json.loads(re.search(r"^HEALTHCHECK .*?CMD (\[.*\])$", joined, re.M)[1])
    assert check[:2] == ["python", "-c"]
    assert "8000" not in check[2] and "os.environ['CATCHSIM_HTTP_PORT']" in check[2]
    assert "/health" in check[2]
    # the probe and the entrypoint read the same variable, so any port serves and is probed
    for port in ("8000", "9123"):
        environment = {
            "CATCHSIM_HTTP_PORT": port,
            "CATCHSIM_ZENOH_PORT": "7447",
            "CATCHSIM_ZMQ_PORT": "23000",
        }
        args = build_parser().parse_args(_server_argv(environment, ["--scene", "catch_6dof"]))
        assert args.http == ("0.0.0.0", int(port))
    assert _env_defaults(server)["CATCHSIM_HTTP_PORT"] == "8000"


def test_dockerfiles_use_a_pinned_base_and_existing_sources() -> None:
    for name in ("server.Dockerfile", "tests.Dockerfile"):
        text = _dockerfile(name)
        assert re.search(
            r"^FROM python:3\.11\.\d+-slim-bookworm(@sha256:[0-9a-f]{64})?$", text, re.M
        ), name
        for line in re.findall(r"^COPY (.+)$", text, re.M):
            *sources, _ = line.split()
            for src in sources:
                assert (ROOT / src).exists(), f"{name}: COPY {src} does not exist"
        installs = re.findall(r"pip install ([^;&\n]+)", text)
        assert installs, name
        for install in installs:
            assert "-c constraints.txt" in install, f"{name}: pip install {install}"
    server = _dockerfile("server.Dockerfile")
    cmd = re.search(r"^CMD (\[.*\])$", server, re.M).group(1)
    build_parser().parse_args(_server_argv(_env_defaults(server), json.loads(cmd)))


def test_tests_image_takes_the_cpu_torch_by_default() -> None:
    text = _dockerfile("tests.Dockerfile")
    assert re.search(r"^ARG TORCH_INDEX_URL=https://download\.pytorch\.org/whl/cpu$", text, re.M)
    assert '--index-url "$TORCH_INDEX_URL" torch' in text
    assert "torch==2.13.0" in (ROOT / "constraints.txt").read_text()
    assert "args" not in _compose()["services"]["tests"]["build"]  # the default applies


def test_dockerignore_keeps_the_context_small() -> None:
    # compose builds with the repository root as context, so the file must sit there
    patterns = {
        line.strip()
        for line in (ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    for heavy in (".venv", "results", ".git", "**/__pycache__", ".pytest_cache", ".ruff_cache"):
        assert heavy in patterns, heavy
    copied = set()
    for name in ("server.Dockerfile", "tests.Dockerfile"):
        for line in re.findall(r"^COPY (.+)$", _dockerfile(name), re.M):
            copied.update(line.split()[:-1])
    assert not copied & patterns, copied & patterns


def test_install_path_pins_torch() -> None:
    setup = (ROOT / "scripts" / "setup.sh").read_text()
    assert "constraints.txt" in setup
    assert "torch==2.13.0" in (ROOT / "constraints.txt").read_text()
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert '"torch>=2.2"' in pyproject  # other versions stay allowed elsewhere


def test_api_reference_is_generated_from_the_registry() -> None:
    assert (ROOT / "docs" / "api.md").read_text() == reference(), (
        "docs/api.md is stale: python -m catchsim_server.apidoc > docs/api.md"
    )
    assert command_table() in (ROOT / "README.md").read_text(), (
        "README's command table is stale: paste catchsim_server.apidoc.command_table()"
    )


def test_readme_quick_start_is_two_commands_that_ci_runs() -> None:
    readme = (ROOT / "README.md").read_text()
    block = readme.split("## Quick start", 1)[1].split("```", 2)[1]
    commands = [c for c in block.splitlines()[1:] if c.strip() and not c.startswith("#")]
    assert len(commands) == 2, commands
    ci = (ROOT / ".ci" / "run").read_text()
    test_command = shlex.split(commands[1].split("#")[0])
    assert " ".join(test_command) in ci


def _compose_server_argv(name: str) -> list[str]:
    server = _compose(name)["services"]["server"]
    environment = {**_env_defaults(_dockerfile("server.Dockerfile")), **server["environment"]}
    return _server_argv(environment, server["command"])


def test_the_server_container_does_not_start_without_the_token() -> None:
    """compose.yaml's server command, run by the real server with no CATCHSIM_TOKEN (as a
    container started without it would be), is refused before it binds 0.0.0.0."""
    argv = _compose_server_argv("compose.yaml")
    assert "--allow-unauthenticated" not in argv
    env = {k: v for k, v in os.environ.items() if k != TOKEN_ENV}
    done = subprocess.run(
        [sys.executable, "-m", "catchsim_server.cli", *argv],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert done.returncode == 2 and "ready" not in done.stdout
    assert "refusing to serve" in done.stderr and "--allow-unauthenticated" in done.stderr


def test_the_open_compose_variant_says_so_explicitly() -> None:
    open_compose = _compose("compose.open.yaml")
    services = open_compose["services"]
    assert set(services) == {"server", "tests"}
    assert TOKEN_ENV not in services["server"]["environment"]
    assert "CATCHSIM_SERVER_TOKEN" not in services["tests"]["environment"]
    assert sorted(services["server"]["ports"]) == [
        "127.0.0.1:23000:23000",
        "127.0.0.1:7447:7447",
        "127.0.0.1:8000:8000",
    ]
    for svc in services.values():
        context = (ROOT / "docker" / svc["build"]["context"]).resolve()
        assert context == ROOT
        assert (context / svc["build"]["dockerfile"]).is_file()
    args = build_parser().parse_args(_compose_server_argv("compose.open.yaml"))
    assert args.allow_unauthenticated and args.http[0] == "0.0.0.0"
    # the same run as compose.yaml but for the token
    tokened = _compose()["services"]
    assert services["tests"]["environment"] == {
        k: v for k, v in tokened["tests"]["environment"].items() if k != "CATCHSIM_SERVER_TOKEN"
    }
    assert services["server"]["command"] == [
        "--allow-unauthenticated",
        *tokened["server"]["command"],
    ]
