"""Static checks of what cannot run here: docker files, the docs generated from code."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import yaml

from catchsim_server.apidoc import command_table, reference
from catchsim_server.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]


def _dockerfile(name: str) -> str:
    return (ROOT / "docker" / name).read_text()


def test_compose_file_is_consistent() -> None:
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    services = compose["services"]
    assert set(services) == {"server", "tests"}
    for svc in services.values():
        context = (ROOT / "docker" / svc["build"]["context"]).resolve()
        assert context == ROOT
        assert (context / svc["build"]["dockerfile"]).is_file()
    build_parser().parse_args(services["server"]["command"])
    env = services["tests"]["environment"]
    conftest = (ROOT / "tests" / "conftest.py").read_text()
    for key in env:
        assert key in conftest
    assert env["CATCHSIM_SERVER_ZENOH"].startswith("tcp/server:")
    assert services["tests"]["depends_on"]["server"]["condition"] == "service_healthy"


def test_dockerfiles_use_the_supported_base_and_existing_sources() -> None:
    for name in ("server.Dockerfile", "tests.Dockerfile"):
        text = _dockerfile(name)
        assert re.search(r"^FROM python:3\.11-slim$", text, re.M), name
        for line in re.findall(r"^COPY (.+)$", text, re.M):
            *sources, _ = line.split()
            for src in sources:
                assert (ROOT / src).exists(), f"{name}: COPY {src} does not exist"
    server = _dockerfile("server.Dockerfile")
    cmd = re.search(r"^CMD (\[.*\])$", server, re.M).group(1)
    build_parser().parse_args(yaml.safe_load(cmd))
    assert "HEALTHCHECK" in server and "/health" in server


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
