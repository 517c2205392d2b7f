"""Every ```python block of README.md runs to its end, as written, against a real server.

The snippets name the server's default addresses (zenoh ``tcp/127.0.0.1:7447``, given to
``simxStart`` as ``"127.0.0.1", 7447``; HTTP ``http://127.0.0.1:8000``). The test rewrites
exactly those spellings to the test server's free ports and fails if any other mention of
the default ports is left, so the README stays as a reader would type it. Each block runs
in its own Python process with a timeout (a block that never exits fails), in README order
and with no pause between them, as a reader pasting them one after the other would: a block
that left the control lease behind makes the next one's control calls fail. The curl block
runs the same way through bash, its server line dropped.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer

README = Path(__file__).resolve().parents[1] / "README.md"
SNIPPET_TIMEOUT = 120.0
"""Seconds a snippet may run before it counts as hung (each needs a few seconds)."""
END = "README-SNIPPET-END"


def _blocks(language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", README.read_text(), re.S | re.M)


def _pointed_at(text: str, server: EmbeddedServer) -> str:
    host, port = server.zenoh_endpoint.removeprefix("tcp/").rsplit(":", 1)
    text = text.replace("tcp/127.0.0.1:7447", server.zenoh_endpoint)
    text = text.replace('"127.0.0.1", 7447', f'"{host}", {port}')
    text = text.replace("http://127.0.0.1:8000", server.http_url)
    left = re.findall(r".*\b(?:7447|8000)\b.*", text)
    assert not left, f"a README address this test does not rewrite: {left}"
    return text


@pytest.fixture(scope="module")
def readme_server() -> Iterator[EmbeddedServer]:
    """The snippets' server, catch_6dof; its lease outlives any test run, so a snippet
    after another gets control only if that one gave it up."""
    with EmbeddedServer("catch_6dof", extra_args=["--lease-timeout", "3600"]) as s:
        yield s


def test_the_readme_has_the_snippets_this_test_runs() -> None:
    python = _blocks("python")
    assert len(python) >= 2
    assert any("import zenoh" in b for b in python)
    assert any("simxStart(" in b for b in python)


def test_every_python_block_runs_to_its_end(readme_server: EmbeddedServer, tmp_path) -> None:
    for k, block in enumerate(_blocks("python")):
        script = tmp_path / f"snippet{k}.py"
        script.write_text(_pointed_at(block, readme_server) + f"\nprint({END!r})\n")
        try:
            done = subprocess.run(
                [sys.executable, str(script)],
                capture_output=True,
                text=True,
                timeout=SNIPPET_TIMEOUT,
                cwd=tmp_path,
            )
        except subprocess.TimeoutExpired as exc:
            pytest.fail(f"README python block {k} did not exit:\n{block}\n{exc.stdout}")
        assert done.returncode == 0, f"README python block {k}:\n{block}\n{done.stderr}"
        assert done.stdout.rstrip().endswith(END), done.stdout
    with Client.http(readme_server.http_url, client_id="after-the-readme") as c:
        assert c.call("get_lease")["holder"] is None
        c.stop()  # a control call, granted at once


@pytest.mark.skipif(shutil.which("curl") is None, reason="no curl on this machine")
def test_the_curl_block_gives_the_outputs_it_shows(readme_server: EmbeddedServer) -> None:
    (block,) = [b for b in _blocks("bash") if "curl " in b]
    lines = [ln for ln in block.splitlines() if not ln.startswith("catchsim-server ")]
    shown = [ln.removeprefix("# ") for ln in lines if ln.startswith("# {")]
    with Client.http(readme_server.http_url, client_id="curl-setup") as c:
        c.stop()  # the snippet starts the simulation itself
    try:
        done = subprocess.run(
            ["bash", "-euo", "pipefail", "-c", _pointed_at("\n".join(lines), readme_server)],
            capture_output=True,
            text=True,
            timeout=SNIPPET_TIMEOUT,
        )
    finally:
        # curl sends no client id, so the lease is held by 'anonymous' until released
        httpx.post(f"{readme_server.http_url}/v1/release_control", json={}, trust_env=False)
    assert done.returncode == 0, done.stderr
    replies, text, decoder = [], done.stdout.strip(), json.JSONDecoder()
    while text:  # curl prints the bodies back to back
        reply, end = decoder.raw_decode(text)
        replies.append(reply)
        text = text[end:].lstrip()
    assert len(replies) == sum(ln.startswith("curl ") for ln in lines)
    assert replies[0]["scene"] == "catch_6dof"
    assert all("error" not in r for r in replies[:-1])
    assert shown and replies[-1] == json.loads(shown[-1])
