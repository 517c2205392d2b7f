#!/usr/bin/env bash
# Quick start, command 2: set up, check lint and types, then run the test suite
# (integration tests start real servers). Arguments go to pytest (e.g. -m "not slow").
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
cd "$root"
"$root/.venv/bin/ruff" check --quiet .
"$root/.venv/bin/mypy"
exec "$root/.venv/bin/python" -m pytest "$@"
